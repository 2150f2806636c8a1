"""One error rule for every fit of the report (docs/report.md, "Errors: one rule for
every fit").

- `run_scatter_weights`: the fit's weights from the run-to-run scatter of the repeats,
  pooled over the fit's points (relative model), never the pulls' own blocking errors;
  with one repeat per point, relative weights only.
- `error_scale`: the factor on a fit's errors, the pooled scatter and the residuals
  together, widened to Student's t 68.3 % interval, and the note that says so (and when
  the model misfits the points).
- `gls` / `wls`: the one least-squares solve every fit goes through; `reweighted` puts
  the relative scatter on a first fit's values instead of the noisy means.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy import stats

from rig.report.tables import Point

ONE_SIGMA = float(stats.norm.cdf(1.0))  # 0.8413: the upper end of a 68.3 % interval


@dataclass(frozen=True)
class Weights:
    """Fit errors of some points: ``e`` are 1-sigma errors from the run-to-run scatter
    pooled over the points (relative model), with ``pool_dof`` degrees of freedom; with
    ``pool_dof`` 0 (one repeat per point: no scatter measured) they are only relative
    weights (``|y|``: the run scatter is relative) and the fit's scale comes from its
    residuals alone (`error_scale`)."""

    e: np.ndarray
    pool_dof: int


def run_scatter_weights(pts: Sequence[Point], value: str = "mu_eff", rms: str = "mu_rms",
             model: np.ndarray | None = None) -> Weights:
    """`Weights` of ``value`` (a Point attribute) over ``pts``, from the scatter ``rms`` of
    their repeats pooled over them. The pulls' own (blocking) errors are never used: they
    leave out the run-to-run scatter, which is 10 times larger. The relative scatter is
    put on ``model``, a fit's values at the points, when given (`reweighted`), else on the
    measured means."""
    y = np.array([getattr(p, value) for p in pts], dtype=float)
    r = np.array([getattr(p, rms) for p in pts], dtype=float)
    n = np.array([p.count for p in pts], dtype=float)
    use = (n > 1) & np.isfinite(r) & np.isfinite(y) & (y != 0)
    dof = int(np.sum(n[use] - 1))
    size = np.abs(y if model is None else np.asarray(model, dtype=float))
    # a point at (or extrapolated to) 0 has no relative error: the curve's typical size
    typical = float(np.nanmean(size)) if np.any(size > 0) else 1.0
    size = np.where(np.isfinite(size) & (size > 0), size, typical)
    if dof <= 0:
        return Weights(size, 0)
    rel = math.sqrt(float(np.sum((n[use] - 1) * (r[use] / y[use]) ** 2)) / dof)
    if not rel > 0:  # identical repeats (a noiseless model): no scatter to weigh with
        return Weights(size, 0)
    return Weights(rel * size / np.sqrt(n), dof)


LACK_OF_FIT_P = 0.05  # residuals this unlikely under the repeats' scatter: said in the note


class ErrorScale(NamedTuple):
    """Factor on a fit's errors (weighted with `Weights`), its degrees of freedom, and the
    note that says where the error comes from."""

    factor: float
    dof: int
    note: str


def lack_of_fit(chi2: float, dof_fit: int, pool_dof: int) -> float:
    """p-value of the residuals about a fit against the repeats' pooled scatter (the F
    test of lack of fit); NaN when either has no degree of freedom."""
    if pool_dof <= 0 or dof_fit <= 0 or not math.isfinite(chi2):
        return math.nan
    return float(stats.f.sf(chi2 / dof_fit, dof_fit, pool_dof))


def error_scale(chi2: float, dof_fit: int, pool_dof: int) -> ErrorScale:
    """The `ErrorScale` of a fit weighted with `Weights`: one rule for every fit.

    The pooled scatter of 3 repeats at 3 velocities has 6 degrees of freedom: a fit that
    takes it as exact states errors whose 1-sigma interval covers 64 % of the time, not
    68 % (Student t), and ignores what the residuals about the fit say. So the variance is
    pooled over both, the repeats about their means and the means about the fit,
    (pool_dof + chi2) / (pool_dof + dof_fit) in units of the pooled one, and the error is
    widened to the 68.3 % quantile of Student's t with that many degrees of freedom (1.07
    for 8, 1.02 for 32). When the residuals are beyond the repeats' scatter (lack of fit p
    < LACK_OF_FIT_P) the note says the model misfits the points: the value is then the
    best fit of that model over them, and the widened error is kept (the points may also
    scatter more than their repeats say; using the repeats alone was tried and did not
    change the measured coverage, README "Coverage of the stated errors"). With one repeat
    per point (no pool) the residuals alone give the scale, sqrt(chi2 / dof_fit) times t
    with dof_fit; with neither (no degree of freedom at all) the error is unknown: NaN.
    """
    pool, fit = max(pool_dof, 0), max(dof_fit, 0)
    dof = pool + fit
    if dof <= 0 or not math.isfinite(chi2):
        return ErrorScale(math.nan, 0, "error unknown: no degree of freedom")
    if pool > 0:
        note = (f"error: 68.3 % interval (Student t, {dof} dof: scatter of the repeats "
                "and the residuals)")
        p = lack_of_fit(chi2, fit, pool)
        if p < LACK_OF_FIT_P:
            note = (f"the model misfits these points (lack of fit p = {p:.2g}, reduced "
                    f"chi^2 {chi2 / fit:.3g}): the value is its best fit over them; " + note)
    else:
        note = (f"error: 68.3 % interval from the residuals alone (Student t, {dof} dof; "
                "one repeat per point, no run scatter measured)")
    return ErrorScale(math.sqrt((pool + chi2) / dof) * t_one_sigma(dof), dof, note)


def t_one_sigma(dof: int) -> float:
    """The 68.3 % quantile of Student's t (1 for infinite dof, NaN for none)."""
    return float(stats.t.ppf(ONE_SIGMA, dof)) if dof > 0 else math.nan


def goodness(chi2: float, dof: int, pool: int) -> tuple[float, float]:
    """(reduced chi^2, p-value) of a fit weighted with `Weights`: against the pooled
    scatter (F distribution); NaN without a pool (the weights are only relative)."""
    p = lack_of_fit(chi2, dof, pool)
    return (chi2 / dof if math.isfinite(p) else math.nan), p


def gls(design: np.ndarray, y: np.ndarray, cov: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, float]:
    """Generalised least squares of y = design @ coef with covariance ``cov`` of y: the
    coefficients, their covariance and chi^2 (every fit of this module goes through it)."""
    chol = np.linalg.cholesky(cov)
    dw = np.linalg.solve(chol, design)
    yw = np.linalg.solve(chol, y)
    coef, *_ = np.linalg.lstsq(dw, yw, rcond=None)
    return coef, np.linalg.inv(dw.T @ dw), float(np.sum((yw - dw @ coef) ** 2))


def wls(design: np.ndarray, y: np.ndarray, e: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, float]:
    """`gls` with independent errors ``e``."""
    return gls(design, y, np.diag(e**2))


def line_design(x: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones_like(x), x])


def reweighted(pts: Sequence[Point], design: np.ndarray, y: np.ndarray, w8: Weights
                ) -> tuple[np.ndarray, np.ndarray, float, Weights]:
    """`wls` of y = design @ coef, then once more with the relative scatter put on the
    first fit's values instead of the measured means (iteratively reweighted least
    squares). On the measured means a point that fluctuated low gets a smaller error and
    more weight: the fit leans to the low side and its weights, hence its error, move with
    the noise of the campaign; on a fit's values they do not."""
    coef, _, _ = wls(design, y, w8.e)
    fitted = design @ coef
    if np.all(np.isfinite(fitted)) and np.all(fitted > 0):
        w8 = run_scatter_weights(pts, model=fitted)
    coef, cov, chi2 = wls(design, y, w8.e)
    return coef, cov, chi2, w8
