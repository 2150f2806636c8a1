"""What changes the forecast: one knob at a time, each with its rig time.

Families (each against the protocol as written, the other knobs kept):
- ``repeats`` 1 .. 6 (every sweep),
- ``distance`` x0.5 .. x3 (every pull),
- ``velocities``: n log-spaced over the protocol's own range (every sweep over velocity),
- ``levels``: n drive levels evenly spaced over the protocol's own range (only where the
  model knows every level: the simulated rig).
The rig time of each is `rig validate`'s estimate of the modified protocol; a variant
that fails validation (e.g. the stage travel) is kept with its problem.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rig.config import RigConfig
from rig.plan.design import Variant, design, load_variant, log_velocities
from rig.plan.forecast import Forecast, forecast
from rig.plan.model import MeasurementModel
from rig.protocol.errors import ProtocolError
from rig.vocabulary.plan import Plan

REPEATS = (1, 2, 3, 4, 5, 6)
DISTANCES = (0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
VELOCITY_COUNTS = (2, 3, 4, 5, 6, 8, 10, 12)
LEVEL_COUNTS = (2, 3, 4, 6)


@dataclass(frozen=True)
class Row:
    family: str  # "protocol", "repeats", "distance", "velocities", "levels"
    setting: str  # "3", "x1.5", "5", ...
    variant: Variant
    rig_time_s: float
    forecast: Forecast | None
    problem: str = ""  # why the variant is not a valid protocol


def velocity_range(plan: Plan) -> tuple[float, float, int]:
    vs = sorted({round(s.velocity_m_s, 12) for s in design(plan)})
    return vs[0], vs[-1], len(vs)


def level_range(plan: Plan) -> list[float]:
    return sorted({s.drive.value for s in design(plan) if s.drive.kind == "fraction"})


def level_texts(lo: float, hi: float, n: int) -> tuple[str, ...]:
    return tuple(f"{float(f'{(lo + (hi - lo) * i / (n - 1)) * 100:.3g}'):g} %"
                 for i in range(n))


def evaluate(plan: Plan, v: Variant, model: MeasurementModel, rig: RigConfig | None, *,
             draws: int, seed: int, family: str = "", setting: str = "") -> Row:
    """One variant: validated, timed and forecast."""
    try:
        p = load_variant(plan, v, rig)
    except ProtocolError as exc:
        return Row(family, setting, v, math.nan, None, exc.problems[0] if exc.problems
                   else "invalid")
    return Row(family, setting, v, p.estimated_s,
               forecast(design(p), model, draws=draws, seed=seed))


def variations(plan: Plan, model: MeasurementModel, rig: RigConfig | None, *,
               draws: int = 200, seed: int = 0,
               families: Sequence[str] = ("repeats", "distance", "velocities", "levels")
               ) -> list[Row]:
    """The protocol, then each family's rows (see the module doc)."""
    rows = [evaluate(plan, Variant(), model, rig, draws=draws, seed=seed,
                     family="protocol", setting="as written")]
    lo, hi, nv = velocity_range(plan)
    todo: list[tuple[str, str, Variant]] = []
    if "repeats" in families:
        todo += [("repeats", str(r), Variant(repeats=r)) for r in REPEATS]
    if "distance" in families:
        todo += [("distance", f"x{f:g}", Variant(distance_factor=f)) for f in DISTANCES
                 if f != 1.0]
    if "velocities" in families and nv > 1:
        todo += [("velocities", str(n), Variant(velocities=log_velocities(lo, hi, n)))
                 for n in VELOCITY_COUNTS]
    levels = level_range(plan)
    if "levels" in families and model.levels_known is None and len(levels) >= 2:
        todo += [("levels", str(n), Variant(levels=level_texts(levels[0], levels[-1], n)))
                 for n in LEVEL_COUNTS]
    for family, setting, v in todo:
        rows.append(evaluate(plan, v, model, rig, draws=draws, seed=seed, family=family,
                             setting=setting))
    return rows
