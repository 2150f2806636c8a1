"""What a protocol may ask for: bounds checked before the plan is built.

A value past these cannot run (a step longer than a year, a rate no DAQ module
reaches) or would exhaust the machine while the plan is expanded (a billion repeats, a
frequency list in nanohertz steps). Each bound is far beyond what an experiment on this
rig uses, and is documented in docs/protocols.md ("What the loader refuses"). They
sit in the vocabulary because the step kinds (`rig.steps`) check them too.
"""

from __future__ import annotations

MAX_UNITS = 100_000  # units in a plan, summed over its steps and sweeps
MAX_REPEATS = 10_000  # repeats of one sweep
MAX_FREQUENCIES = 10_000  # frequencies of one frequency_response
MAX_DURATION_S = 365.25 * 86400  # one year: any duration, interval, or a pull's own time
MIN_INTERVAL_S = 1e-6  # a stats interval or a snapshot: one sample at 1 MS/s
MAX_RATE_HZ = 1e6  # record rates and frequencies: above any module of the DAQ
MAX_LENGTH_M = 1.0  # distances, tolerances, lid jumps, bead diameters: the cell is 190 mm
MAX_DRIVE_VPP = 20.0  # the 33522B's largest amplitude into a high impedance
MAX_ACCEL_M_S2 = 1000.0  # about 100 g: a target or an interlock band beyond any sensor
MAX_RETRIES = 100
MAX_SEED = 2**63 - 1  # the run file stores the seed as an HDF5 int64
MAX_NAME_CHARS = 64
