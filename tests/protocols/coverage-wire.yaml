# A short wire campaign for the coverage of the report's errors (README "Coverage of
# the stated errors"): V*, V* (V -> 0), the log law and beta_est, in about 6 h of rig time.
protocol: coverage-wire
rig: ../../protocols/rigs/sim.yaml

steps:
  - prepare: {vibration: 100 %, duration: 2 min, record: {lid: {stats: 1 s}}}
  - tare: {duration: 1 s}
  - sweep:
      over: {vibration: [0 %, 100 %], velocity: [10 um/s, 33 um/s, 100 um/s, 330 um/s, 1 mm/s]}
      repeats: 3
      order: shuffled
      each:
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 2 s,
                 record: {force: auto, lid: auto}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
