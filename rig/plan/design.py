"""A protocol's measurement design (which pulls, how many of each) and its variants.

`design(plan)` reads the pulls of a validated, expanded `Plan`: one `PullSpec` per
(intruder, vibration, velocity, distance) with the number of units that pull it.
`Variant` names what the operator allows to change (repeats, a factor on every pull's
distance, the number of velocities, the vibration levels); `variant_text` applies it to
the protocol's YAML and `load_variant` validates and estimates the result exactly as
``rig validate`` does (`rig.protocol.load.loads_protocol`). The preparation, the tare,
the order, the fault policies and the interlocks are never touched.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rig.config import RigConfig
from rig.plan.levels import LevelChoice, split_steps
from rig.protocol.load import loads_protocol
from rig.steps.pull import Pull
from rig.units import to_si
from rig.vocabulary.plan import Plan
from rig.vocabulary.values import Vibration, format_velocity, vibration_text
from rig.yamlsource import loads


@dataclass(frozen=True)
class PullSpec:
    """One kind of pull of the design; ``repeats``: how many units pull it."""

    series: str  # "wire" or "bead 2 mm", as the report names its curves
    intruder: str  # "wire" or "bead"
    bead_diameter_m: float  # 0 for the wire
    vibration: str  # the level as written ("100 %")
    drive: Vibration
    velocity_m_s: float
    distance_m: float
    repeats: int

    @property
    def key(self) -> tuple[str, str, float]:
        return (self.series, self.vibration, round(self.velocity_m_s, 12))


def series_name(intruder: str, bead_diameter_m: float) -> str:
    """The report's curve label (`rig.report.runs.PullRecord.series`)."""
    return f"bead {bead_diameter_m * 1e3:g} mm" if intruder == "bead" else "wire"


def design(plan: Plan) -> list[PullSpec]:
    """The pulls of ``plan``, grouped by kind, in the order they first appear."""
    found: dict[tuple[str, str, float, float], list[Any]] = {}
    for unit in plan.units:
        for step in unit.steps:
            if not isinstance(step, Pull):
                continue
            d = step.intruder.bead_diameter_m or 0.0
            series = series_name(step.intruder.name, d)
            label = str(unit.params.get("vibration") or vibration_text(step.vibration))
            key = (series, label, round(step.velocity_m_s, 12), round(step.travel_m, 12))
            entry = found.setdefault(key, [step, 0, d])
            entry[1] += 1
    return [PullSpec(series=k[0], intruder=s.intruder.name, bead_diameter_m=d,
                     vibration=k[1], drive=s.vibration, velocity_m_s=s.velocity_m_s,
                     distance_m=s.travel_m, repeats=n)
            for k, (s, n, d) in found.items()]


# ---- variants of the protocol text ------------------------------------------------------
@dataclass(frozen=True)
class Variant:
    """What changes against the protocol: None keeps the protocol's own."""

    repeats: int | None = None
    distance_factor: float = 1.0
    velocities: tuple[float, ...] | None = None  # m/s, in every sweep over velocity
    levels: tuple[str, ...] | None = None  # vibration levels as written ("50 %")
    #: repeats and velocities per vibration level (`rig.plan.levels`), over the above
    per_level: tuple[LevelChoice, ...] | None = None

    def describe(self) -> str:
        parts = []
        if self.per_level is not None:
            parts.append("; ".join(c.describe() for c in self.per_level))
        if self.repeats is not None:
            parts.append(f"repeats {self.repeats}")
        if self.distance_factor != 1.0:
            parts.append(f"distance x{self.distance_factor:g}")
        if self.velocities is not None:
            parts.append(f"{len(self.velocities)} velocities "
                         f"({format_velocity(min(self.velocities))} .. "
                         f"{format_velocity(max(self.velocities))})")
        if self.levels is not None:
            parts.append(f"{len(self.levels)} levels ({', '.join(self.levels)})")
        return ", ".join(parts) or "the protocol as written"


def velocity_text(v: float) -> str:
    """A velocity with its unit, two significant digits ("3.3 um/s", "1 mm/s")."""
    if v < 1e-3:
        return f"{float(f'{v * 1e6:.2g}'):g} um/s"
    return f"{float(f'{v * 1e3:.2g}'):g} mm/s"


def log_velocities(lo: float, hi: float, n: int) -> tuple[float, ...]:
    """``n`` velocities log-spaced from ``lo`` to ``hi``, rounded to two digits."""
    if n < 2:
        return (lo,)
    out = []
    for i in range(n):
        v = lo * (hi / lo) ** (i / (n - 1))
        out.append(to_si(velocity_text(v), "m/s"))
    return tuple(sorted(set(out)))


def _pulls(node: Any) -> Iterable[dict[str, Any]]:
    """Every pull body in the protocol's steps (top level and in sweeps' each)."""
    if isinstance(node, list):
        for item in node:
            yield from _pulls(item)
    elif isinstance(node, dict):
        for key, value in node.items():
            if key == "pull" and isinstance(value, dict):
                yield value
            else:
                yield from _pulls(value)


def _sweeps(node: Any) -> Iterable[dict[str, Any]]:
    if isinstance(node, list):
        for item in node:
            yield from _sweeps(item)
    elif isinstance(node, dict):
        for key, value in node.items():
            if key == "sweep" and isinstance(value, dict):
                yield value
            yield from _sweeps(value)


def _distance_text(metres: float) -> str:
    return f"{float(f'{metres * 1e3:.3g}'):g} mm"


def variant_data(text: str, where: str, v: Variant) -> dict[str, Any]:
    """The protocol's YAML data with ``v`` applied (a deep copy)."""
    data, _ = loads(text, where)
    data = copy.deepcopy(data)
    steps = data.get("steps") if isinstance(data, dict) else None
    for sweep in _sweeps(steps):
        if v.repeats is not None:
            sweep["repeats"] = int(v.repeats)
        over = sweep.get("over")
        if isinstance(over, dict):
            if v.velocities is not None and isinstance(over.get("velocity"), list) \
                    and len(over["velocity"]) > 1:
                over["velocity"] = [velocity_text(x) for x in v.velocities]
            if v.levels is not None and isinstance(over.get("vibration"), list):
                over["vibration"] = list(v.levels)
    if v.per_level is not None and isinstance(steps, list):
        data["steps"] = steps = split_steps(steps, v.per_level, velocity_text)
    if v.distance_factor != 1.0:
        for pull in _pulls(steps):
            if "distance" in pull:
                d = to_si(pull["distance"], "m", where=f"{where} pull.distance")
                pull["distance"] = _distance_text(d * v.distance_factor)
    return data


def dump(data: dict[str, Any], header: str = "") -> str:
    """YAML text of protocol data, with a ``#`` comment header."""
    body = yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=100)
    head = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) if header else ""
    return head + body


def variant_text(plan: Plan, v: Variant) -> str:
    return dump(variant_data(plan.text, str(plan.path), v))


def load_variant(plan: Plan, v: Variant, rig: RigConfig | None) -> Plan:
    """The variant validated and estimated as ``rig validate`` would (its ``rig:`` is
    read relative to the original protocol's folder). Raises ProtocolError."""
    if v == Variant():
        return plan
    return loads_protocol(variant_text(plan, v), plan.path, rig=rig, seed=plan.seed)


def relocated(data: dict[str, Any], protocol: Path, out: Path) -> dict[str, Any]:
    """``data`` whose relative ``rig:`` still names the same file from ``out``'s folder."""
    rig = data.get("rig")
    if isinstance(rig, str) and not Path(rig).is_absolute():
        target = (protocol.parent / rig).resolve()
        import os

        try:
            rel = os.path.relpath(target, out.parent.resolve())
        except ValueError:  # another drive
            rel = str(target)
        # beside the protocol or below it: relative; anywhere else: the absolute path
        data = {**data, "rig": str(target) if rel.startswith(("../..", "..\\..")) else rel}
    return data
