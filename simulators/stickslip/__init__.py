"""The paper's spring-block model (section 4), solved event by event in closed form.

>>> from simulators.stickslip import mean_force
>>> r = mean_force(0.1, 7.0, 10.0)
>>> r.regime.value, round(r.value, 4)
('slipping', 0.0927)

Run ``python -m simulators.stickslip --help`` for the figure-4 reproductions.
"""

from .api import (
    Grid,
    MeanForce,
    ModelInputError,
    Regime,
    Threshold,
    Trajectory,
    mean_force,
    mean_force_grid,
    threshold,
    threshold_estimate,
    trajectory,
)

__all__ = [
    "Grid",
    "MeanForce",
    "ModelInputError",
    "Regime",
    "Threshold",
    "Trajectory",
    "mean_force",
    "mean_force_grid",
    "threshold",
    "threshold_estimate",
    "trajectory",
]
