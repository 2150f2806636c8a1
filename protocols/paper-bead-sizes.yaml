# The bead-size series of figure 5: F_b grows linearly with D. Beads D = 2, 3, 4 and
# 6 mm, one after the other, an operator step between them to change the bead. The
# wire-alone reference is in paper-bead.yaml. Shortened to 4 velocities and 3 repeats
# per size, at both vibration levels.
protocol: paper-bead-sizes
rig: rigs/sim.yaml
attended: true                  # operator steps: a person must be there

steps:
  - operator: {message: "glue the 2 mm bead on the wire, then confirm"}
  - sweep:
      name: bead 2 mm
      over:
        vibration: [0 %, 100 %]
        velocity: [3.3 um/s, 33 um/s, 500 um/s, 3.3 mm/s]
      repeats: 3
      order: interleaved
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: {bead: 2 mm}, distance: 20 mm, return: true, settle: 10 s}
  - operator: {message: "replace the bead by the 3 mm one, then confirm"}
  - sweep:
      name: bead 3 mm
      over:
        vibration: [0 %, 100 %]
        velocity: [3.3 um/s, 33 um/s, 500 um/s, 3.3 mm/s]
      repeats: 3
      order: interleaved
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: {bead: 3 mm}, distance: 20 mm, return: true, settle: 10 s}
  - operator: {message: "replace the bead by the 4 mm one, then confirm"}
  - sweep:
      name: bead 4 mm
      over:
        vibration: [0 %, 100 %]
        velocity: [3.3 um/s, 33 um/s, 500 um/s, 3.3 mm/s]
      repeats: 3
      order: interleaved
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: {bead: 4 mm}, distance: 20 mm, return: true, settle: 10 s}
  - operator: {message: "replace the bead by the 6 mm one, then confirm"}
  - sweep:
      name: bead 6 mm
      over:
        vibration: [0 %, 100 %]
        velocity: [3.3 um/s, 33 um/s, 500 um/s, 3.3 mm/s]
      repeats: 3
      order: interleaved
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: {bead: 6 mm}, distance: 20 mm, return: true, settle: 10 s}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
