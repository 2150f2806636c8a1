# Changed physics for the coverage ensembles: a lower V*, a stronger log hardening, a
# larger run-to-run scatter, longer bead hardening.
packing:
  params: {linear_velocity: 5.0e-4, wire_beta: 0.12, run_scatter: 0.08, bead_hardening_length: 3.0e-3}
