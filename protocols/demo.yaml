# A short demonstration on the simulated rig: figure 3 of the paper in miniature.
# A 2 min preparation at the maximal drive, a tare, then 12 pulls of 10 mm: 3 velocities
# (33 um/s, 100 um/s, 330 um/s) x 2 vibration levels (0 %, 100 %) x 2 repeats, in a
# shuffled order. Each pull is long enough for the report's steady-window rule (the
# wire's overshoot relaxes over about 1 mm, the rule needs about 7 mm past it), and the
# velocities lie below half the vibrated packing's V* (about 0.85 mm/s), where the
# report fits V*: vibration lowers the friction 7 to 80 times and makes it grow almost
# linearly with V, while without vibration it barely changes. About half an hour of rig
# time; a few seconds on the simulated rig.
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
  # Every velocity at every vibration level, twice (the error bars: rms over repeats).
  - sweep:
      over: {vibration: [0 %, 100 %], velocity: [33 um/s, 100 um/s, 330 um/s]}
      repeats: 2
      order: shuffled
      each:
        # The stage goes back to its start after each pull, so the 12 pulls fit the travel.
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 2 s,
                 record: {force: auto, lid: auto, accel: 1 s every 30 s}}

on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
