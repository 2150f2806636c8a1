# The paper's figure 5: the drag of a bead D = 2 mm glued on the wire. F_b is
# F(wire + bead) - F(wire alone) at the same V, so the run first pulls the wire alone
# at every velocity, then a person glues the bead, then the same pulls with the bead.
# 3 repeats each (the paper's bead points are means over 3 runs).
# Other bead sizes: paper-bead-sizes.yaml.
protocol: paper-bead
rig: rigs/sim.yaml
attended: true                  # there is an operator step: a person must be there

steps:
  - sweep:
      name: wire alone
      over:
        vibration: [0 %, 100 %]
        velocity: [1 um/s, 3.3 um/s, 10 um/s, 33 um/s, 100 um/s, 330 um/s, 500 um/s, 1 mm/s, 5 mm/s]
      repeats: 3
      order: interleaved        # passes alternately forward and backward over V
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: wire, distance: 20 mm, return: true, settle: 10 s}
  # The run stops here until the operator confirms.
  - operator: {message: "glue the 2 mm bead on the wire at the cell's mid-width, then confirm"}
  - sweep:
      name: bead 2 mm
      over:
        vibration: [0 %, 100 %]
        velocity: [1 um/s, 3.3 um/s, 10 um/s, 33 um/s, 100 um/s, 330 um/s, 500 um/s, 1 mm/s, 5 mm/s]
      repeats: 3
      order: interleaved
      each:
        - prepare: {vibration: 100 %, duration: 4 h}
        - tare: {}
        - pull: {intruder: {bead: 2 mm}, distance: 20 mm, return: true, settle: 10 s}

on_fault: {link_lost: suspend, overload: skip_unit, accel_out_of_band: suspend,
           default: abort}
