# Paper-wire's proposal with ends that differ: 0 % 1 um/s x7, 5 mm/s x11, 100 um/s x2;
# 100 % 3.3 um/s x6, 100 um/s x18, 33 um/s x2; 10 mm pulls (210.2 h).
# For forecasts only (README, "Work-precision benchmark"): rig plan THIS_FILE --sim
# --no-variations --draws 2000. Each velocity is a sweep of its own, so the units run
# velocity after velocity: a slow drift of the rig would enter beta's contrast. The
# forecast does not model a drift; a protocol for the rig would shuffle the ends
# together, which needs one sweep with per-velocity repeats.
protocol: unequal-ends
rig: ../../protocols/rigs/sim.yaml
steps:
- sweep:
    over:
      vibration:
      - 0 %
      velocity:
      - 1 um/s
    repeats: 7
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
- sweep:
    over:
      vibration:
      - 0 %
      velocity:
      - 5 mm/s
    repeats: 11
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
- sweep:
    over:
      vibration:
      - 0 %
      velocity:
      - 100 um/s
    repeats: 2
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
- sweep:
    over:
      vibration:
      - 100 %
      velocity:
      - 3.3 um/s
    repeats: 6
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
- sweep:
    over:
      vibration:
      - 100 %
      velocity:
      - 100 um/s
    repeats: 18
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
- sweep:
    over:
      vibration:
      - 100 %
      velocity:
      - 33 um/s
    repeats: 2
    order: shuffled
    each:
    - prepare:
        vibration: 100 %
        duration: 4 h
        record:
          lid:
            stats: 10 s
          accel: 1 s every 10 min
    - tare: {}
    - pull:
        intruder: wire
        distance: 10 mm
        return: true
        settle: 10 s
        record:
          force: auto
          lid: auto
          accel: 1 s every 10 min
on_fault:
  link_lost: suspend
  overload: skip_unit
  stage_fault: abort
  accel_out_of_band: suspend
  lid_jump: skip_unit
  default: abort
interlocks:
  accel_rms:
    max: 0.6 g
  lid_jump: 0.5 mm
  settle: 30 s
  hysteresis: 10 %
resume:
  reprepare_after_idle: 30 min
  prepare: first
