# A short bead campaign for the coverage of the report's errors (README "Coverage of
# the stated errors"): F_b against D (slope, intercept) and mu_eff ~ D^p.
protocol: coverage-bead
rig: ../../protocols/rigs/sim.yaml
attended: true

steps:
  - prepare: {vibration: 100 %, duration: 2 min, record: {lid: {stats: 1 s}}}
  - tare: {duration: 1 s}
  - sweep:
      name: wire
      over: {vibration: [0 %], velocity: [33 um/s]}
      repeats: 3
      each:
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 2 s, record: {force: auto}}
  - operator: {message: "glue the 2 mm bead"}
  - sweep:
      name: bead 2 mm
      over: {vibration: [0 %], velocity: [33 um/s]}
      repeats: 3
      each:
        - pull: {intruder: {bead: 2 mm}, distance: 10 mm, return: true, settle: 2 s, record: {force: auto}}
  - operator: {message: "glue the 3 mm bead"}
  - sweep:
      name: bead 3 mm
      over: {vibration: [0 %], velocity: [33 um/s]}
      repeats: 3
      each:
        - pull: {intruder: {bead: 3 mm}, distance: 10 mm, return: true, settle: 2 s, record: {force: auto}}
  - operator: {message: "glue the 4 mm bead"}
  - sweep:
      name: bead 4 mm
      over: {vibration: [0 %], velocity: [33 um/s]}
      repeats: 3
      each:
        - pull: {intruder: {bead: 4 mm}, distance: 10 mm, return: true, settle: 2 s, record: {force: auto}}
  - operator: {message: "glue the 6 mm bead"}
  - sweep:
      name: bead 6 mm
      over: {vibration: [0 %], velocity: [33 um/s]}
      repeats: 3
      each:
        - pull: {intruder: {bead: 6 mm}, distance: 10 mm, return: true, settle: 2 s, record: {force: auto}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
