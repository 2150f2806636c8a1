"""Per-level choices of a variant: repeats and velocities that differ between the
vibration levels of a sweep.

A sweep's ``repeats`` and ``over.velocity`` hold for every point of its product, so a
variant whose levels differ splits the sweep into one sweep per level, in the order the
levels are written, each with the sweep's own ``each`` (preparation, tare, pull), order
and seed, and that level's repeats and velocities. What that changes, and is said in the
proposal: the units of one level run together (each level shuffled among itself when the
sweep is ``shuffled``) instead of shuffled across levels, so a slow drift of the rig
would follow the level. A variant whose levels make the same choice keeps the sweep
whole.

Ends-weighted repeats (``interior_repeats``): the two ends of a level's velocities (the
slowest and the fastest) pulled ``repeats`` times, the velocities between them
``interior_repeats`` times. A sweep's repeats hold for every velocity, so that level's
sweep is split once more, into a sweep over the two ends and one over the interior (in
that order, names ``-ends`` / ``-interior``), each with the sweep's own ``each``, order
and seed: the ends and the interior run apart, each shuffled among itself when the sweep
is ``shuffled``. A slope in ln V is best measured at the ends (its error goes like
sigma / (sqrt(N) sd(ln V))); the interior's few pulls test the law's form (the report
fits a law over "all velocities" only with at least 3 of them).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rig.errors import ConfigError
from rig.units import to_si
from rig.vocabulary.values import format_velocity


@dataclass(frozen=True)
class LevelChoice:
    """One vibration level's repeats and velocities; None keeps the protocol's own."""

    level: str  # as the plan names it ("100 %")
    repeats: int | None = None
    velocities: tuple[float, ...] | None = None  # m/s
    #: repeats of the velocities between the two ends (``repeats`` then holds for the
    #: ends); None: every velocity ``repeats`` times
    interior_repeats: int | None = None

    @property
    def ends_weighted(self) -> bool:
        return self.interior_repeats is not None and self.interior_repeats != self.repeats

    def describe(self) -> str:
        parts = []
        vs = sorted(self.velocities) if self.velocities is not None else None
        if self.ends_weighted and vs is not None and len(vs) >= 3:
            ends = f"{format_velocity(vs[0])}, {format_velocity(vs[-1])}"
            mid = ", ".join(format_velocity(v) for v in vs[1:-1])
            return (f"{self.level}: ends ({ends}) x{self.repeats}, "
                    f"interior ({mid}) x{self.interior_repeats}")
        if self.ends_weighted:
            parts.append(f"ends x{self.repeats}, interior x{self.interior_repeats}")
        elif self.repeats is not None:
            parts.append(f"repeats {self.repeats}")
        if vs is not None:
            parts.append(f"{len(vs)} velocities ("
                         + ", ".join(format_velocity(v) for v in vs) + ")")
        return f"{self.level}: " + (", ".join(parts) or "as written")


def same_level(a: object, b: str) -> bool:
    """Whether a level as written in YAML (``"0 %"``, ``"0%"``) is the plan's ``b``."""
    return re.sub(r"\s+", "", str(a)).lower() == re.sub(r"\s+", "", b).lower()


def _choice(choices: Sequence[LevelChoice], level: object) -> LevelChoice | None:
    return next((c for c in choices if same_level(level, c.level)), None)


def _apply(sweep: dict[str, Any], c: LevelChoice | None,
           velocity_text: Any) -> list[dict[str, Any]]:
    """The sweep with the choice applied: one sweep, or the ends' and the interior's
    when the choice is ends-weighted and the sweep has 3 velocities or more."""
    if c is None:
        return [sweep]
    if c.repeats is not None:
        sweep["repeats"] = int(c.repeats)
    over = sweep.get("over")
    if not (isinstance(over, dict) and isinstance(over.get("velocity"), list)):
        return [sweep]
    if c.velocities is not None:
        over["velocity"] = [velocity_text(x) for x in sorted(c.velocities)]
    vs = over["velocity"]
    if not c.ends_weighted or len(vs) < 3:
        return [sweep]
    # sorted by value: the written list need not be (the choice's velocities are)
    try:
        vs = sorted(vs, key=lambda x: to_si(x, "m/s"))
    except ConfigError:  # left to validation, which names the file, line and value
        return [sweep]
    ends, interior = copy.deepcopy(sweep), copy.deepcopy(sweep)
    ends["over"]["velocity"] = [vs[0], vs[-1]]
    interior["over"]["velocity"] = vs[1:-1]
    interior["repeats"] = int(c.interior_repeats or 1)
    for part, tag in ((ends, "ends"), (interior, "interior")):
        if isinstance(part.get("name"), str):
            part["name"] = f"{part['name']}-{tag}"
    return [ends, interior]


def _slug(level: object) -> str:
    return re.sub(r"[^0-9A-Za-z]+", "", str(level).replace("%", "pct")) or "level"


def _pull_level(sweep: dict[str, Any]) -> object | None:
    """The level a sweep without ``over.vibration`` pulls at (its pull's own)."""
    for step in sweep.get("each") or []:
        if isinstance(step, dict) and isinstance(step.get("pull"), dict):
            return step["pull"].get("vibration")
    return None


def split_steps(steps: list[Any], choices: Sequence[LevelChoice],
                velocity_text: Any) -> list[Any]:
    """``steps`` with each sweep given its levels' choices (split per level when they
    differ, see the module doc)."""
    out: list[Any] = []
    for item in steps:
        sweep = item.get("sweep") if isinstance(item, dict) else None
        if not isinstance(sweep, dict):
            out.append(item)
            continue
        over = sweep.get("over")
        if not isinstance(over, dict):
            over = {}
        levels = over.get("vibration")
        if not isinstance(levels, list):
            out += [{**item, "sweep": s} for s in _apply(
                sweep, _choice(choices, _pull_level(sweep)), velocity_text)]
            continue
        mine = [_choice(choices, lv) for lv in levels]
        if len({(c.repeats, c.velocities, c.interior_repeats if c.ends_weighted else None)
                if c else None for c in mine}) <= 1:
            out += [{**item, "sweep": s} for s in _apply(sweep, mine[0], velocity_text)]
            continue
        for lv, c in zip(levels, mine, strict=True):
            part = copy.deepcopy(sweep)
            part["over"]["vibration"] = [lv]
            if isinstance(part.get("name"), str):
                part["name"] = f"{part['name']}-{_slug(lv)}"
            out += [{**item, "sweep": s} for s in _apply(part, c, velocity_text)]
    return out


def splits(steps: list[Any], choices: Sequence[LevelChoice]) -> bool:
    """Whether the choices split a sweep of ``steps`` per level (its levels then run
    apart)."""
    plain = [LevelChoice(c.level, c.repeats, c.velocities) for c in choices]
    return len(split_steps(steps, plain, str)) != len(steps)


def ends_split(choices: Sequence[LevelChoice]) -> list[LevelChoice]:
    """The choices that are ends-weighted (their level's ends and interior run apart)."""
    return [c for c in choices if c.ends_weighted]
