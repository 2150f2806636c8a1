"""Fits of the effective-friction curves (scipy's curve_fit, weighted least squares).

- `fit_linear`: mu_eff = V / V* through the origin over the points flagged linear.
- `fit_log`: mu_eff = mu0 + beta ln(V / V0) with V0 fixed (not fitted).
- `beta_est`: beta from two velocities as in the paper (3.3e-5 and 5e-4 m/s).
- `fit_force_vs_diameter`: F_b = a + b D with a linearity test (R^2, residuals and the
  significance of an added quadratic term).
- `fit_power_law`: y = A x^p on log-log axes (mu_eff(D) ~ 1/D means p = -1).
- `threshold_vanishing`: the vibration level at which the low-velocity threshold vanishes.

With errors given (``sigma``), they are taken as absolute 1-sigma errors (``absolute_sigma``):
the parameter errors then follow from them and chi^2 / dof is the goodness of fit; a
reduced chi^2 well above 1 says the errors or the model are wrong. Without errors the fit
is unweighted and the parameter errors are scaled by the residual scatter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.optimize import curve_fit

from rig.analysis.estimate import AnalysisError, Estimate

PAPER_BETA_VELOCITIES_M_S = (3.3e-5, 5e-4)


@dataclass(frozen=True)
class GoodnessOfFit:
    """chi^2 of the weighted residuals, its degrees of freedom and the probability of a
    larger chi^2 (NaN without errors or without degrees of freedom)."""

    chi2: float
    dof: int
    p_value: float

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else math.nan


def _kept(
    x: np.ndarray, y: np.ndarray, sigma: np.ndarray | None, mask: np.ndarray | None
) -> np.ndarray:
    """Indices of the points with finite x, y and positive finite error, inside mask."""
    keep = np.isfinite(np.asarray(x, dtype=float)) & np.isfinite(np.asarray(y, dtype=float))
    if sigma is not None:
        ss = np.asarray(sigma, dtype=float)
        keep &= np.isfinite(ss) & (ss > 0)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)
    return np.flatnonzero(keep)


def _prepare(
    x: np.ndarray, y: np.ndarray, sigma: np.ndarray | None, mask: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    xx = np.asarray(x, dtype=float)
    yy = np.asarray(y, dtype=float)
    if xx.shape != yy.shape:
        raise AnalysisError(f"x and y differ in shape: {xx.shape} vs {yy.shape}")
    keep = np.isfinite(xx) & np.isfinite(yy)
    ss = None
    if sigma is not None:
        ss = np.asarray(sigma, dtype=float)
        if ss.shape != xx.shape:
            raise AnalysisError(f"errors and data differ in shape: {ss.shape} vs {xx.shape}")
        keep &= np.isfinite(ss) & (ss > 0)
    if mask is not None:
        keep &= np.asarray(mask, dtype=bool)
    return xx[keep], yy[keep], (ss[keep] if ss is not None else None)


def _goodness(resid: np.ndarray, sigma: np.ndarray | None, n_par: int) -> GoodnessOfFit:
    dof = resid.size - n_par
    if sigma is None:
        chi2 = math.nan
        p = math.nan
    else:
        chi2 = float(np.sum((resid / sigma) ** 2))
        p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else math.nan
    return GoodnessOfFit(chi2=chi2, dof=dof, p_value=p)


def _curve_fit(model, x, y, sigma, p0):  # type: ignore[no-untyped-def]
    popt, pcov = curve_fit(
        model, x, y, p0=p0, sigma=sigma, absolute_sigma=sigma is not None
    )
    return np.asarray(popt, dtype=float), np.asarray(pcov, dtype=float)


@dataclass(frozen=True)
class LinearFit:
    """mu_eff = V / V*: ``slope`` = 1 / V* (s/m); errors are 1 sigma (V* by the delta
    method, sigma_V* = sigma_slope / slope^2)."""

    v_star_m_s: float
    v_star_stderr: float
    slope: float
    slope_stderr: float
    n: int
    goodness: GoodnessOfFit


def fit_linear(
    velocity_m_s: np.ndarray,
    mu: np.ndarray,
    mu_err: np.ndarray | None = None,
    *,
    mask: np.ndarray | None = None,
) -> LinearFit:
    """Weighted least squares of mu = V / V* through the origin over the points where
    ``mask`` is true (all by default)."""
    v, m, s = _prepare(velocity_m_s, mu, mu_err, mask)
    if v.size < 1 or (s is None and v.size < 2):
        raise AnalysisError(f"{v.size} points are too few for the linear regime fit")
    guess = float(np.sum(v * m) / np.sum(v * v))
    popt, pcov = _curve_fit(lambda vv, k: k * vv, v, m, s, [guess])
    k = float(popt[0])
    sk = float(math.sqrt(pcov[0, 0])) if np.isfinite(pcov[0, 0]) else math.nan
    if k <= 0:
        raise AnalysisError(f"the fitted slope {k:g} s/m is not positive: not a linear regime")
    return LinearFit(
        v_star_m_s=1.0 / k, v_star_stderr=sk / k**2, slope=k, slope_stderr=sk, n=int(v.size),
        goodness=_goodness(m - k * v, s, 1),
    )


@dataclass(frozen=True)
class LogFit:
    """mu = mu0 + beta ln(V / V0), V0 fixed; ``cov`` = [[var mu0, cov], [cov, var beta]]."""

    mu0: float
    beta: float
    mu0_stderr: float
    beta_stderr: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    v0_m_s: float
    n: int
    goodness: GoodnessOfFit

    def predict(self, velocity_m_s: np.ndarray | float) -> np.ndarray:
        return self.mu0 + self.beta * np.log(np.asarray(velocity_m_s, dtype=float) / self.v0_m_s)


def fit_log(
    velocity_m_s: np.ndarray,
    mu: np.ndarray,
    mu_err: np.ndarray | None = None,
    *,
    v0_m_s: float | None = None,
    mask: np.ndarray | None = None,
) -> LogFit:
    """Weighted least squares of mu = mu0 + beta ln(V / V0). ``v0_m_s`` is fixed; by
    default the geometric mean of the velocities used (mu0 and beta then barely correlate)."""
    v, m, s = _prepare(velocity_m_s, mu, mu_err, mask)
    if np.any(v <= 0):
        raise AnalysisError("velocities must be > 0 for a logarithmic fit")
    if np.unique(v).size < 2 or (s is None and v.size < 3):
        raise AnalysisError(f"{v.size} points are too few for the logarithmic fit")
    v0 = float(np.exp(np.mean(np.log(v)))) if v0_m_s is None else float(v0_m_s)
    lv = np.log(v / v0)
    slope, icpt = np.polyfit(lv, m, 1)  # starting point only
    popt, pcov = _curve_fit(lambda x, a, b: a + b * x, lv, m, s, [icpt, slope])
    a, b = (float(p) for p in popt)
    return LogFit(
        mu0=a, beta=b, mu0_stderr=float(math.sqrt(pcov[0, 0])),
        beta_stderr=float(math.sqrt(pcov[1, 1])),
        cov=((float(pcov[0, 0]), float(pcov[0, 1])), (float(pcov[1, 0]), float(pcov[1, 1]))),
        v0_m_s=v0, n=int(v.size), goodness=_goodness(m - (a + b * lv), s, 2),
    )


def beta_est(
    mu_low: Estimate,
    mu_high: Estimate,
    *,
    v_low_m_s: float = PAPER_BETA_VELOCITIES_M_S[0],
    v_high_m_s: float = PAPER_BETA_VELOCITIES_M_S[1],
) -> Estimate:
    """beta_est = (mu(V_high) - mu(V_low)) / ln(V_high / V_low), independent errors in
    quadrature (each mu a mean over repeats, as in the paper's figure 5d)."""
    if not (0 < v_low_m_s < v_high_m_s):
        raise AnalysisError(f"need 0 < V_low < V_high, got {v_low_m_s}, {v_high_m_s}")
    span = math.log(v_high_m_s / v_low_m_s)
    return Estimate(
        value=(mu_high.value - mu_low.value) / span,
        stderr=math.hypot(mu_high.stderr, mu_low.stderr) / span,
        n_eff=min(mu_low.n_eff, mu_high.n_eff),
        method=f"two-point slope between V={v_low_m_s:g} and {v_high_m_s:g} m/s",
    )


def beta_est_from_curve(
    velocity_m_s: np.ndarray,
    mu: np.ndarray,
    mu_err: np.ndarray,
    *,
    v_low_m_s: float = PAPER_BETA_VELOCITIES_M_S[0],
    v_high_m_s: float = PAPER_BETA_VELOCITIES_M_S[1],
    rtol: float = 0.05,
) -> Estimate:
    """`beta_est` from the points of a curve at the two velocities (within ``rtol``)."""
    v = np.asarray(velocity_m_s, dtype=float)
    m = np.asarray(mu, dtype=float)
    e = np.asarray(mu_err, dtype=float)

    def pick(target: float) -> Estimate:
        rel = np.abs(v / target - 1.0)
        i = int(np.argmin(rel))
        if not rel[i] <= rtol:
            raise AnalysisError(f"no point at V = {target:g} m/s (within {rtol:.0%})")
        return Estimate(value=float(m[i]), stderr=float(e[i]), n_eff=math.nan, method="point")

    return beta_est(pick(v_low_m_s), pick(v_high_m_s), v_low_m_s=v_low_m_s,
                    v_high_m_s=v_high_m_s)


@dataclass(frozen=True)
class DiameterFit:
    """F_b = intercept + slope D, and the linearity test.

    ``r2``: (weighted) coefficient of determination; ``residuals``: data - line (N);
    ``quad_coef`` (N/m^2) with its error and two-sided p-value, from F_b = a + b D + c D^2
    (NaN with fewer than 4 diameters); ``linear``: the quadratic term is not significant at
    ``alpha`` (None when it cannot be tested)."""

    slope: float
    slope_stderr: float
    intercept: float
    intercept_stderr: float
    cov: tuple[tuple[float, float], tuple[float, float]]
    r2: float
    residuals: tuple[float, ...]
    goodness: GoodnessOfFit
    quad_coef: float
    quad_stderr: float
    quad_p: float
    linear: bool | None
    n: int


def fit_force_vs_diameter(
    diameter_m: np.ndarray,
    force_n: np.ndarray,
    force_err: np.ndarray | None = None,
    *,
    alpha: float = 0.05,
) -> DiameterFit:
    """Straight line of F_b against D, and whether a quadratic term is needed."""
    d, f, s = _prepare(diameter_m, force_n, force_err, None)
    if np.unique(d).size < 2 or (s is None and d.size < 3):
        raise AnalysisError(f"{d.size} diameters are too few for a line")
    p1, c1 = _curve_fit(lambda x, a, b: a + b * x, d, f, s, [0.0, float(np.ptp(f) / np.ptp(d))])
    resid = f - (p1[0] + p1[1] * d)
    w = np.ones_like(f) if s is None else 1.0 / s**2
    fbar = np.sum(w * f) / np.sum(w)
    ss_tot = float(np.sum(w * (f - fbar) ** 2))
    r2 = 1.0 - float(np.sum(w * resid**2)) / ss_tot if ss_tot > 0 else math.nan
    qc = qs = qp = math.nan
    linear: bool | None = None
    if np.unique(d).size >= 4 and (s is not None or d.size >= 5):
        p2, c2 = _curve_fit(lambda x, a, b, c: a + b * x + c * x * x, d, f, s,
                            [p1[0], p1[1], 0.0])
        qc, qs = float(p2[2]), float(math.sqrt(c2[2, 2]))
        t = qc / qs if qs > 0 else math.inf
        # absolute errors: normal; errors from the scatter: Student t with n - 3 dof
        qp = float(2 * stats.norm.sf(abs(t))) if s is not None else float(
            2 * stats.t.sf(abs(t), d.size - 3))
        linear = qp > alpha
    return DiameterFit(
        slope=float(p1[1]), slope_stderr=float(math.sqrt(c1[1, 1])), intercept=float(p1[0]),
        intercept_stderr=float(math.sqrt(c1[0, 0])),
        cov=((float(c1[0, 0]), float(c1[0, 1])), (float(c1[1, 0]), float(c1[1, 1]))),
        r2=r2, residuals=tuple(float(r) for r in resid), goodness=_goodness(resid, s, 2),
        quad_coef=qc, quad_stderr=qs, quad_p=qp, linear=linear, n=int(d.size),
    )


@dataclass(frozen=True)
class PowerLawFit:
    """y = prefactor * x^exponent, fitted as ln y = ln A + p ln x."""

    exponent: float
    exponent_stderr: float
    prefactor: float
    n: int
    goodness: GoodnessOfFit


def fit_power_law(
    x: np.ndarray, y: np.ndarray, y_err: np.ndarray | None = None
) -> PowerLawFit:
    """Straight line on log-log axes; errors of y become sigma_y / y on ln y."""
    xx, yy, s = _prepare(x, y, y_err, None)
    keep = (xx > 0) & (yy > 0)
    xx, yy = xx[keep], yy[keep]
    s = s[keep] if s is not None else None
    if np.unique(xx).size < 2 or (s is None and xx.size < 3):
        raise AnalysisError(f"{xx.size} positive points are too few for a power law")
    lx, ly = np.log(xx), np.log(yy)
    ls = s / yy if s is not None else None
    slope, icpt = np.polyfit(lx, ly, 1)
    p, c = _curve_fit(lambda u, a, b: a + b * u, lx, ly, ls, [icpt, slope])
    return PowerLawFit(
        exponent=float(p[1]), exponent_stderr=float(math.sqrt(c[1, 1])),
        prefactor=float(math.exp(p[0])), n=int(xx.size),
        goodness=_goodness(ly - (p[0] + p[1] * lx), ls, 2),
    )


@dataclass(frozen=True)
class VanishingFit:
    """Vibration level at which the low-velocity threshold vanishes (``found`` False when
    the data do not define it; ``extrapolated`` when it lies beyond the levels measured)."""

    level: float
    level_stderr: float
    slope: float
    intercept: float
    used: tuple[int, ...]  # indices (into the arrays given) of the falling-branch points
    floor: float
    found: bool
    extrapolated: bool
    method: str


def _line_then_floor(
    x: np.ndarray, y: np.ndarray, s: np.ndarray | None, k: int, floor: float | None
) -> tuple[float, np.ndarray, np.ndarray, float, float]:
    """(score, line params, line cov, floor, floor error) of a line through the first k
    points and a constant after them; the score is chi^2 + 2 (number of parameters)."""
    xs, ys = x[:k], y[:k]
    ss = s[:k] if s is not None else None
    p, c = _curve_fit(lambda u, a, b: a + b * u, xs, ys, ss,
                      [float(ys.max()), float(np.polyfit(xs, ys, 1)[0])])
    resid = [ys - (p[0] + p[1] * xs)]
    n_par = 2
    fl = 0.0 if floor is None else float(floor)
    fl_err = 0.0
    if k < x.size:
        rest, rs = y[k:], (s[k:] if s is not None else None)
        if floor is None:
            w = np.ones_like(rest) if rs is None else 1.0 / rs**2
            fl = float(np.sum(w * rest) / np.sum(w))
            if rs is not None:
                fl_err = float(1.0 / math.sqrt(np.sum(w)))
            elif rest.size > 1:
                fl_err = float(np.std(rest, ddof=1) / math.sqrt(rest.size))
            n_par += 1
        resid.append(rest - fl)
    r = np.concatenate(resid)
    if s is not None:
        score = float(np.sum((r / s) ** 2)) + 2.0 * n_par
    else:
        score = x.size * math.log(max(float(np.mean(r**2)), 1e-300)) + 2.0 * n_par
    return score, p, c, fl, fl_err


def threshold_vanishing(
    level: np.ndarray,
    mu_low_v: np.ndarray,
    mu_err: np.ndarray | None = None,
    *,
    floor: float | None = None,
) -> VanishingFit:
    """Where the threshold mu(V_lowest) extrapolates to zero against the vibration level.

    Method: the threshold falls with the vibration (linearly in the spring-block model,
    F_th = 1 - gamma) until it is gone; beyond, mu at the lowest velocity stays at the small
    viscous value of the linear regime (the floor), which is also present below. A segmented
    fit -- a weighted straight line through the k lowest levels, a constant (the floor)
    through the others -- is made for every k >= 2 and the k with the smallest
    chi^2 + 2 (number of parameters) is kept (a change-point fit; without errors
    n ln(RSS / n) replaces chi^2). The threshold, mu minus the floor, is extrapolated
    along the line to zero: the level is where the line meets the floor, its error from
    the line's covariance and the floor's error (delta method, conditional on the split).
    With no point on the floor the floor is 0. ``floor`` fixes the constant (e.g. 0)
    instead of fitting it. ``level`` may be in any unit (drive fraction, Vpp, rms
    acceleration); the result is in the same unit. ``found`` is False when the line does
    not fall.
    """
    x, y, s = _prepare(level, mu_low_v, mu_err, None)
    orig = _kept(level, mu_low_v, mu_err, None)  # indices into the caller's arrays
    order = np.argsort(x, kind="stable")
    x, y, orig = x[order], y[order], orig[order]
    s = s[order] if s is not None else None
    k_min = 2 if s is not None else 3
    if np.unique(x).size < 2 or x.size < k_min:
        raise AnalysisError(f"{x.size} vibration levels are too few")
    best: tuple[float, int, np.ndarray, np.ndarray, float, float] | None = None
    for k in range(k_min, x.size + 1):
        if np.unique(x[:k]).size < 2:
            continue
        score, p, c, fl, fl_err = _line_then_floor(x, y, s, k, floor)
        if p[1] < 0 and (best is None or score < best[0]):
            best = (score, k, p, c, fl, fl_err)
    nan = math.nan
    method = "segmented fit: line through the lowest levels, constant floor after"
    if best is None:
        return VanishingFit(nan, nan, nan, nan, (), nan, False, False,
                            method + ": the threshold does not fall with the vibration")
    _, k, p, c, fl, fl_err = best
    a, b = float(p[0]), float(p[1])
    x0 = (fl - a) / b
    grad = np.array([-1.0 / b, -(fl - a) / b**2])
    x0_err = float(math.sqrt(max(float(grad @ c @ grad) + (fl_err / b) ** 2, 0.0)))
    return VanishingFit(
        level=x0, level_stderr=x0_err, slope=b, intercept=a,
        used=tuple(int(i) for i in orig[:k]), floor=fl, found=True,
        extrapolated=not (x.min() <= x0 <= x.max()),
        method=f"{method}; {k} of {x.size} levels on the line, extrapolated to the floor",
    )
