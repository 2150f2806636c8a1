"""Parsed document -> units of work in execution order, with stable ids.

Numbering: units are numbered in the order they are written, a sweep's points in
product order (the last variable of ``over`` varying fastest) and, within a point,
its repeats. That number, and so the id, does not depend on the sweep order or the
seed: the same protocol text always gives the same ids.

Orders of a sweep with N points and R repeats:

- ``sequential``: point by point, the R repeats of a point back to back;
- ``interleaved``: R passes over all the points, forward in odd passes (1, 3, ...) and
  backward in even ones, so a drift linear in time does not correlate with any swept
  variable: with R even, every point's mean position in time is the same;
- ``shuffled``: the N x R units in a random order, the permutation drawn by
  ``numpy.random.Generator(PCG64(seed)).permutation(N * R)``, with the sweep's own
  ``seed`` or else the protocol's.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.protocol.parse import Document, Sweep
from rig.steps import registry
from rig.vocabulary.plan import Step
from rig.vocabulary.values import (
    G,
    Intruder,
    Vibration,
    format_intruder,
    format_velocity,
    format_vibration,
    vibration_text,
)


@dataclass(frozen=True)
class Draft:
    """A unit before its estimate: everything but the time and data figures."""

    id: str
    label: str
    params: dict[str, float | str | int]
    steps: tuple[Step, ...]


def sweep_order(n_points: int, repeats: int, order: str, seed: int | None) -> list[tuple[int, int]]:
    """(point, repeat) pairs, 0-based, in execution order."""
    if order == "sequential":
        return [(p, r) for p in range(n_points) for r in range(repeats)]
    if order == "interleaved":
        out: list[tuple[int, int]] = []
        for r in range(repeats):
            points = range(n_points) if r % 2 == 0 else range(n_points - 1, -1, -1)
            out.extend((p, r) for p in points)
        return out
    if order == "shuffled":
        if seed is None:
            raise ValueError("a shuffled sweep needs a seed")
        canonical = [(p, r) for p in range(n_points) for r in range(repeats)]
        perm = np.random.Generator(np.random.PCG64(seed)).permutation(len(canonical))
        return [canonical[int(i)] for i in perm]
    raise ValueError(f"unknown order {order!r}")


def expand(doc: Document, seed: int | None) -> list[Draft]:
    """Units in execution order. ``seed`` is the plan's (used by shuffled sweeps without
    their own seed)."""
    drafts: list[Draft] = []
    number = 0
    for item in doc.items:
        if not isinstance(item, Sweep):
            slug = _slug_text(item.name) if item.name else _kind(item)
            drafts.append(Draft(f"u{number:04d}-{slug}", registry.kind_of(item).label(item),
                                {"kind": _kind(item)}, (item,)))
            number += 1
            continue
        base = number
        n, r_total = len(item.points), item.repeats
        number += n * r_total
        sweep_seed = item.seed if item.seed is not None else seed
        for p, r in sweep_order(n, r_total, item.order, sweep_seed):
            point = item.points[p]
            uid = f"u{base + p * r_total + r:04d}-{_point_slug(item, point.values, r)}"
            params: dict[str, float | str | int] = {
                "sweep": item.number, "point": p, "repeat": r + 1, "repeats": r_total}
            for var, value in point.values.items():
                params.update(_param(var, value))
            drafts.append(Draft(uid, _point_label(item, point.values, point.steps, r),
                                params, point.steps))
    return drafts


def _kind(step: Step) -> str:
    return registry.kind_of(step).name


def _param(var: str, value: object) -> dict[str, float | str | int]:
    if isinstance(value, Vibration):
        return {"vibration": format_vibration(value), "vibration_kind": value.kind,
                "vibration_value": value.value}
    if isinstance(value, Intruder):
        return {"intruder": format_intruder(value),
                "bead_diameter_m": value.bead_diameter_m or 0.0}
    return {"velocity_m_s": float(value)}  # type: ignore[arg-type]


def _point_label(sweep: Sweep, values: Mapping[str, Any], steps: tuple[Step, ...],
                 r: int) -> str:
    kinds = "+".join(dict.fromkeys(_kind(s) for s in steps))
    parts = []
    for var, value in values.items():
        if var == "velocity":
            parts.append(f"V={format_velocity(value)}")
        elif var == "vibration":
            parts.append(f"vib={vibration_text(value)}")
        else:
            parts.append(format_intruder(value))
    named = f" ({sweep.name})" if sweep.name else ""
    return (f"sweep {sweep.number}{named} {kinds} {' '.join(parts)} "
            f"repeat {r + 1}/{sweep.repeats}")


def _point_slug(sweep: Sweep, values: Mapping[str, Any], r: int) -> str:
    parts = [f"s{sweep.number}"]
    for var, value in values.items():
        if var == "velocity":
            parts.append(f"v{_num(value * 1e6)}ums")
        elif var == "vibration":
            unit = {"fraction": "pct", "volts": "vpp", "rms": "g"}[value.kind]
            scale = {"fraction": 100.0, "volts": 1.0, "rms": 1 / G}[value.kind]
            parts.append(f"vib{_num(value.value * scale)}{unit}")
        else:
            bead = value.bead_diameter_m
            parts.append("wire" if bead is None else f"bead{_num(bead * 1e3)}mm")
    parts.append(f"r{r + 1}")
    return "-".join(parts)


def _num(x: float) -> str:
    return f"{x:.4g}".replace(".", "p").replace("-", "m").replace("+", "")


def _slug_text(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "step"
