# The paper's figure 2: the accelerometer's rms vs the drive frequency, at the maximal
# drive. The square wave's frequency is stepped from 50 Hz to 1000 Hz in 10 Hz steps;
# at each one the drive dwells 2 s and the accelerometer rms is stored per 0.5 s.
protocol: frequency-response
rig: rigs/sim.yaml

steps:
  - prepare: {vibration: 100 %, duration: 10 min}   # a settled packing first
  - frequency_response:
      frequencies: {from: 50 Hz, to: 1000 Hz, step: 10 Hz}
      vibration: 100 %
      dwell: 2 s
      record: {accel: {stats: 0.5 s}, lid: {stats: 1 s}}
