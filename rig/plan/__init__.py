"""``rig plan``: what a protocol buys before it runs.

- `design`: the protocol's pulls (`PullSpec`) and its variants (`Variant`).
- `model`: the measurement model, from the simulated rig (`sim_model`) or from earlier
  run files (`runs_model`).
- `forecast`: Monte Carlo through the report's own fits -> per-quantity errors.
- `variations`: the errors against repeats, pull distance, velocities and levels, with
  the rig time of each (`rig validate`'s estimate).
- `target`: ``--target "V*: 2 %"`` parsed, and the cheapest allowed protocol that meets
  every target.
- `output`: the table, plan.csv, plan.png and the proposed protocol's YAML.
"""

from rig.plan.design import PullSpec, Variant, design
from rig.plan.forecast import Forecast, Quantity, forecast
from rig.plan.model import MeasurementModel, PlanError, PullModel, runs_model, sim_model

__all__ = ["Forecast", "MeasurementModel", "PlanError", "PullModel", "PullSpec", "Quantity",
           "Variant", "design", "forecast", "runs_model", "sim_model"]
