# The coverage-wire campaign at 100 % only (README "Coverage of the stated errors"): without
# the 0 % pulls between them, the 100 % points scatter as their repeats say.
protocol: coverage-wire-vibrated
rig: ../../protocols/rigs/sim.yaml

steps:
  - prepare: {vibration: 100 %, duration: 2 min, record: {lid: {stats: 1 s}}}
  - tare: {duration: 1 s}
  - sweep:
      over: {vibration: [100 %], velocity: [10 um/s, 33 um/s, 100 um/s, 330 um/s, 1 mm/s]}
      repeats: 3
      order: shuffled
      each:
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 2 s,
                 record: {force: auto, lid: auto}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
