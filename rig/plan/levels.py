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
"""

from __future__ import annotations

import copy
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rig.vocabulary.values import format_velocity


@dataclass(frozen=True)
class LevelChoice:
    """One vibration level's repeats and velocities; None keeps the protocol's own."""

    level: str  # as the plan names it ("100 %")
    repeats: int | None = None
    velocities: tuple[float, ...] | None = None  # m/s

    def describe(self) -> str:
        parts = []
        if self.repeats is not None:
            parts.append(f"repeats {self.repeats}")
        if self.velocities is not None:
            vs = sorted(self.velocities)
            parts.append(f"{len(vs)} velocities ("
                         + ", ".join(format_velocity(v) for v in vs) + ")")
        return f"{self.level}: " + (", ".join(parts) or "as written")


def same_level(a: object, b: str) -> bool:
    """Whether a level as written in YAML (``"0 %"``, ``"0%"``) is the plan's ``b``."""
    return re.sub(r"\s+", "", str(a)).lower() == re.sub(r"\s+", "", b).lower()


def _choice(choices: Sequence[LevelChoice], level: object) -> LevelChoice | None:
    return next((c for c in choices if same_level(level, c.level)), None)


def _apply(sweep: dict[str, Any], c: LevelChoice | None,
           velocity_text: Any) -> dict[str, Any]:
    if c is None:
        return sweep
    if c.repeats is not None:
        sweep["repeats"] = int(c.repeats)
    over = sweep.get("over")
    if c.velocities is not None and isinstance(over, dict) \
            and isinstance(over.get("velocity"), list):
        over["velocity"] = [velocity_text(x) for x in sorted(c.velocities)]
    return sweep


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
        over = sweep.get("over") if isinstance(sweep.get("over"), dict) else {}
        levels = over.get("vibration")
        if not isinstance(levels, list):
            out.append({**item, "sweep": _apply(sweep, _choice(choices, _pull_level(sweep)),
                                                velocity_text)})
            continue
        mine = [_choice(choices, lv) for lv in levels]
        if len({(c.repeats, c.velocities) if c else None for c in mine}) <= 1:
            out.append({**item, "sweep": _apply(sweep, mine[0], velocity_text)})
            continue
        for lv, c in zip(levels, mine, strict=True):
            part = copy.deepcopy(sweep)
            part["over"]["vibration"] = [lv]
            if isinstance(part.get("name"), str):
                part["name"] = f"{part['name']}-{_slug(lv)}"
            out.append({**item, "sweep": _apply(part, c, velocity_text)})
    return out


def splits(steps: list[Any], choices: Sequence[LevelChoice]) -> bool:
    """Whether the choices split a sweep of ``steps`` (its levels then run apart)."""
    return len(split_steps(steps, choices, str)) != len(steps)
