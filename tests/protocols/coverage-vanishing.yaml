# A short wire campaign for the coverage of the report's errors (README "Coverage of
# the stated errors"): the vibration level where the V -> 0 threshold vanishes, from the
# 3 lowest velocities at 6 levels (the simulated rig's gamma = 1 at 33 % of its drive).
protocol: coverage-vanishing
rig: ../../protocols/rigs/sim.yaml

steps:
  - prepare: {vibration: 100 %, duration: 2 min, record: {lid: {stats: 1 s}}}
  - tare: {duration: 1 s}
  - sweep:
      over: {vibration: [0 %, 8 %, 16 %, 24 %, 50 %, 100 %], velocity: [2 um/s, 5 um/s, 10 um/s]}
      repeats: 2
      order: shuffled
      each:
        - pull: {intruder: wire, distance: 8 mm, return: true, settle: 2 s,
                 record: {force: auto}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
