# A log law without vibration, for rig plan's ends-weighted repeats: 5 velocities x 4
# repeats, each unit re-prepared for 30 min, so that a unit costs about the same at any
# velocity and a slope in ln V is cheapest measured at the two ends
# (tests/test_plan_ends.py).
protocol: ends-wire
rig: ../../protocols/rigs/sim.yaml

steps:
  - sweep:
      over: {vibration: [0 %], velocity: [10 um/s, 33 um/s, 100 um/s, 330 um/s, 1 mm/s]}
      repeats: 4
      order: shuffled
      seed: 7
      name: curve
      each:
        - prepare: {vibration: 100 %, duration: 30 min, record: {lid: {stats: 1 s}}}
        - tare: {duration: 1 s}
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 2 s,
                 record: {force: auto, lid: auto}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
