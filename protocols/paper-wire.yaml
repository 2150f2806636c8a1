# The paper's figure 3: the wire's effective friction vs pulling velocity, without
# vibration and at the maximal vibration. 8 velocities x 2 vibration levels x 5 repeats
# = 80 units; each unit re-prepares the packing for 4 h at the maximal drive, zeroes the
# force probe and pulls the wire 20 mm, then brings the stage back.
# About 400 h of rig time: `rig validate protocols/paper-wire.yaml` prints the figure.
protocol: paper-wire
rig: rigs/sim.yaml              # for the real rig: rigs/lab.yaml

steps:
  - sweep:
      over:
        vibration: [0 %, 100 %]
        velocity: [1 um/s, 3.3 um/s, 10 um/s, 33 um/s, 100 um/s, 330 um/s, 1 mm/s, 5 mm/s]
      repeats: 5                # the paper's points are means over 5 runs (error bar: rms)
      order: shuffled           # so that a slow drift of the rig does not follow V; the
                                # seed is drawn and recorded in the run (or set 'seed:')
      each:
        - prepare: {vibration: 100 %, duration: 4 h,
                    record: {lid: {stats: 10 s}, accel: 1 s every 10 min}}
        - tare: {}
        # The vibration and the velocity come from the sweep. 'auto' stores the force at
        # one sample per micrometre of travel (1 S/s at 1 um/s, 1 kS/s from 1 mm/s up).
        - pull: {intruder: wire, distance: 20 mm, return: true, settle: 10 s,
                 record: {force: auto, lid: auto, accel: 1 s every 10 min}}

on_fault:
  link_lost: suspend            # wait for the link to come back, then go on
  overload: skip_unit           # the drag reached the load cell's range: next unit
  stage_fault: abort
  accel_out_of_band: suspend    # the vibration left its band: wait until it is back
  lid_jump: skip_unit           # the packing moved suddenly: this unit is spoiled
  default: abort

interlocks:
  accel_rms: {max: 0.6 g}       # far above the 0.35 g the maximal drive gives
  lid_jump: 0.5 mm
  settle: 30 s                  # back in band for 30 s before the run goes on
  hysteresis: 10 %

resume:
  reprepare_after_idle: 30 min  # after a longer stop the next unit's own 4 h prepare runs
  prepare: first
