"""The numerical core of the analysis: from a pull's samples to the paper's curves.

Independent of the run-file format: every function takes numpy arrays and plain
dataclasses, in SI units.

- `estimate`: `Estimate`, the error of a mean of correlated samples (blocking, IACT), tare.
- `steady`: the steady-state window of a pull and its mean force.
- `derived`: pressure P(h), wire sigma_t and mu_eff, bead F_b and mu_eff.
- `aggregate`: statistics across repeats, pooled errors.
- `fits`: V*, the log regime, beta_est, F_b(D), power law, vanishing threshold.
- `compaction`: packing fraction from the lid height, plateau, frequency response.
"""

from rig.analysis.aggregate import PointStats, Repeat, aggregate, pooled_stderr
from rig.analysis.compaction import (
    FrequencyResponse,
    Plateau,
    accel_rms,
    bed_height,
    frequency_response,
    packing_fraction,
    plateau,
)
from rig.analysis.derived import (
    BeadPairing,
    Cell,
    bead_force,
    bead_mu,
    lid_pressure,
    pressure,
    wire_mu,
    wire_stress,
)
from rig.analysis.estimate import (
    AnalysisError,
    Estimate,
    apply_tare,
    mean_estimate,
    subtract_tare,
    tare_offset_error,
)
from rig.analysis.fits import (
    DiameterFit,
    GoodnessOfFit,
    LinearFit,
    LogFit,
    PowerLawFit,
    VanishingFit,
    beta_est,
    beta_est_from_curve,
    fit_force_vs_diameter,
    fit_linear,
    fit_log,
    fit_power_law,
    threshold_vanishing,
)
from rig.analysis.steady import PullResult, SteadyWindow, analyse_pull, steady_mean, steady_window

__all__ = [
    "AnalysisError",
    "BeadPairing",
    "Cell",
    "DiameterFit",
    "Estimate",
    "FrequencyResponse",
    "GoodnessOfFit",
    "LinearFit",
    "LogFit",
    "Plateau",
    "PointStats",
    "PowerLawFit",
    "PullResult",
    "Repeat",
    "SteadyWindow",
    "VanishingFit",
    "accel_rms",
    "aggregate",
    "analyse_pull",
    "apply_tare",
    "bead_force",
    "bead_mu",
    "bed_height",
    "beta_est",
    "beta_est_from_curve",
    "fit_force_vs_diameter",
    "fit_linear",
    "fit_log",
    "fit_power_law",
    "frequency_response",
    "lid_pressure",
    "mean_estimate",
    "packing_fraction",
    "plateau",
    "pooled_stderr",
    "pressure",
    "steady_mean",
    "steady_window",
    "subtract_tare",
    "tare_offset_error",
    "threshold_vanishing",
    "wire_mu",
    "wire_stress",
]
