"""Statistics across repeats, per (intruder, vibration, velocity).

The paper's error bar is the rms of the repeats, i.e. their sample standard deviation
(ddof = 1): it shows the run-to-run scatter. The standard error of the mean, rms / sqrt(n),
is what a fit should weigh with. When the per-pull errors are given, ``within_stderr``
(sqrt(sum se_i^2) / n) tells how much of the scatter the pulls' own noise explains.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable
from dataclasses import dataclass

import numpy as np

from rig.analysis.estimate import AnalysisError, Estimate


@dataclass(frozen=True)
class Repeat:
    """One pull's result: its point (intruder, vibration, velocity) and its value
    (a force in N, or mu_eff), with the pull's own standard error when known."""

    intruder: str
    vibration: Hashable
    velocity_m_s: float
    value: float
    stderr: float = math.nan


@dataclass(frozen=True)
class PointStats:
    """One point over its repeats. ``rms``: sample standard deviation (the paper's error
    bar; NaN for one repeat); ``stderr``: rms / sqrt(count) (for one repeat, the pull's own
    error); ``within_stderr``: from the pulls' own errors (NaN if not all known)."""

    intruder: str
    vibration: Hashable
    velocity_m_s: float
    mean: float
    rms: float
    stderr: float
    count: int
    within_stderr: float = math.nan

    def as_estimate(self) -> Estimate:
        return Estimate(
            value=self.mean, stderr=self.stderr, n_eff=float(self.count),
            method=f"mean of {self.count} repeats, stderr = rms / sqrt(n)",
        )


def _velocity_groups(velocities: list[float], rtol: float) -> list[list[int]]:
    order = sorted(range(len(velocities)), key=lambda i: velocities[i])
    groups: list[list[int]] = []
    for i in order:
        if groups and math.isclose(velocities[i], velocities[groups[-1][0]], rel_tol=rtol):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _sort_key(p: PointStats) -> tuple[str, int, float | str, float]:
    vib = p.vibration
    if isinstance(vib, int | float) and not isinstance(vib, bool):
        return (p.intruder, 0, float(vib), p.velocity_m_s)
    return (p.intruder, 1, str(vib), p.velocity_m_s)


def aggregate(repeats: Iterable[Repeat], *, velocity_rtol: float = 1e-6) -> list[PointStats]:
    """Group the repeats by (intruder, vibration, velocity within ``velocity_rtol``) and
    return one `PointStats` per group, sorted by intruder, vibration and velocity.
    Non-finite values are left out (a failed pull is not a zero)."""
    by_series: dict[tuple[str, Hashable], list[Repeat]] = {}
    for r in repeats:
        if math.isfinite(r.value):
            by_series.setdefault((r.intruder, r.vibration), []).append(r)
    out: list[PointStats] = []
    for (intruder, vib), rows in by_series.items():
        for group in _velocity_groups([r.velocity_m_s for r in rows], velocity_rtol):
            members = [rows[i] for i in group]
            values = np.array([r.value for r in members])
            n = values.size
            errs = np.array([r.stderr for r in members])
            within = float(np.sqrt(np.sum(errs**2)) / n) if np.all(np.isfinite(errs)) else math.nan
            rms = float(np.std(values, ddof=1)) if n > 1 else math.nan
            stderr = rms / math.sqrt(n) if n > 1 else within
            out.append(
                PointStats(
                    intruder=intruder, vibration=vib,
                    velocity_m_s=float(np.mean([r.velocity_m_s for r in members])),
                    mean=float(values.mean()), rms=rms, stderr=stderr, count=n,
                    within_stderr=within,
                )
            )
    return sorted(out, key=_sort_key)


def pooled_stderr(points: Iterable[PointStats], *, model: str = "relative") -> np.ndarray:
    """Standard errors of the points' means from the scatter pooled over all of them.

    A mean of 5 repeats has an rms that is itself uncertain by ~35 %; weighing a fit with
    such errors favours the points whose scatter happened to be small and makes the fit's
    error too small (the fit tests show it). Pooling the scatter of one curve under a noise
    model gives errors good to a few per cent: ``"relative"`` (rms proportional to the
    mean: rms_i / |mean_i| is common) or ``"absolute"`` (rms common). Points with one repeat
    contribute nothing to the pool but get an error from it.
    """
    pts = list(points)
    n = np.array([p.count for p in pts], dtype=float)
    mean = np.array([p.mean for p in pts], dtype=float)
    rms = np.array([p.rms for p in pts], dtype=float)
    use = (n > 1) & np.isfinite(rms)
    if model == "relative":
        use &= mean != 0
        scale = np.abs(mean)
    elif model == "absolute":
        scale = np.ones_like(mean)
    else:
        raise AnalysisError(f"unknown noise model {model!r}: 'relative' or 'absolute'")
    dof = float(np.sum(n[use] - 1))
    if dof <= 0:
        return np.full(len(pts), math.nan)
    pooled = math.sqrt(float(np.sum((n[use] - 1) * (rms[use] / scale[use]) ** 2)) / dof)
    return pooled * scale / np.sqrt(n)
