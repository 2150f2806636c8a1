# A short demonstration on the simulated rig: a 2 min preparation, a tare, then 4
# pulls of 5 mm (2 velocities x 2 vibration levels). A few minutes of rig time, well
# under a minute of wall time on the simulated rig.
#   rig validate protocols/demo.yaml
#   rig run protocols/demo.yaml --sim
protocol: demo
rig: rigs/sim.yaml
seed: 20260412                  # fixes the shuffled order below

steps:
  # Compact the packing at the maximal drive; the lid height is stored as 1 s statistics.
  - prepare: {vibration: 100 %, duration: 2 min, record: {lid: {stats: 1 s}}}
  # Zero the force probe with the wire at rest.
  - tare: {duration: 1 s}
  # Four pulls: every velocity at every vibration level, in a shuffled order.
  - sweep:
      over: {vibration: [0 %, 100 %], velocity: [1 mm/s, 3.3 mm/s]}
      order: shuffled
      each:
        # The stage goes back to its start after each pull, so the 4 pulls fit the travel.
        - pull: {intruder: wire, distance: 5 mm, return: true, settle: 2 s,
                 record: {force: auto, lid: auto, accel: 1 s every 10 s}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
