# Changed physics for the coverage ensembles: a weaker amplifier (less vibration per
# volt), 5 times the probe noise, twice the overshoot, a smaller scatter.
drive: {amplifier_gain: 16.0}
packing:
  params: {force_noise: 1.0e-4, wire_overshoot: 0.6, bead_overshoot: 1.0, run_scatter: 0.03}
