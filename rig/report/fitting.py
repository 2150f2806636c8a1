"""The report's fits of the points (`rig.report.tables.points`), each a `FitRow` with its
error by the one rule of `rig.report.weighting`, its definition, and a note.

`fits`: V* of the wire's linear regime at the maximal vibration (and V* (V -> 0)),
mu_eff(V0) and beta of the logarithmic regime per vibration level, beta_est from two
velocities, the vibration level at which the wire's threshold vanishes, F_b against D
(slope, linearity) and mu_eff against D (power law) per vibration and velocity. Points
that are not steady are used by no fit: each has a "left out" row, and every fit on its
curve says so. A fit the design cannot support is a row with no value and the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from itertools import takewhile

import numpy as np
from scipy import stats

from rig.analysis import (
    AnalysisError,
    Estimate,
    beta_est,
    fit_linear,
    fit_log,
    threshold_vanishing,
)
from rig.analysis.fits import PAPER_BETA_VELOCITIES_M_S
from rig.report.tables import VELOCITY_RTOL, FitRow, Point, curves, finite_mean, mm_s
from rig.report.weighting import (
    error_scale,
    gls,
    goodness,
    line_design,
    reweighted,
    run_scatter_weights,
    t_one_sigma,
    wls,
)

LINEAR_P_MIN = 1e-3  # a linear-regime fit worse than this (chi^2 p-value) is too long


def linear_points(pts: Sequence[Point]) -> int:
    """How many of the lowest velocities are in the linear regime mu = V / V*: the most
    (at least 2) that a line through the origin fits with neither a chi^2 p-value below
    LINEAR_P_MIN nor, from 3 points, a quadratic term (mu = a V + b V^2) beyond 3 sigma;
    0 when not even the 2 lowest fit. The thresholds are loose on purpose: a test at 5 %
    would cut a truly linear curve every twentieth campaign.

    The errors are pooled from few repeats, so the chi^2 is judged against its F
    distribution and the quadratic term against Student's t with the pool's degrees of
    freedom. With one repeat per point there is no scatter to judge a chi^2 against:
    only the quadratic term is tested, its error from the residuals (t with k - 2)."""
    return regime_points(pts, 1)


def regime_points(pts: Sequence[Point], degree: int) -> int:
    """How many of the lowest velocities a polynomial through the origin of ``degree``
    (mu = a V + ... + c V^degree) fits: the test of `linear_points`, one order up for
    ``degree`` 2 (the chi^2 against the pooled scatter, and the next power's term within 3
    sigma from degree + 2 points on); 0 when not even the degree + 1 lowest fit."""
    v = np.array([p.velocity_m_s for p in pts])
    m = np.array([p.mu_eff for p in pts])
    w8 = run_scatter_weights(pts)
    e, pool = w8.e, w8.pool_dof
    for k in range(len(pts), degree, -1):
        try:
            coef, cov, chi2 = wls(_powers(v[:k], degree), m[:k], e[:k])
        except np.linalg.LinAlgError:
            continue
        if not (np.all(np.isfinite(coef)) and math.isfinite(chi2)):
            continue
        dof_fit = k - degree
        if pool > 0:
            p_fit = (float(stats.f.sf(chi2 / dof_fit, dof_fit, pool)) if dof_fit > 0
                     else 1.0)
            if not p_fit >= LINEAR_P_MIN:
                continue
        if k == degree + 1:
            return k
        coef, cov, chi2 = wls(_powers(v[:k], degree + 1), m[:k], e[:k])
        if pool > 0:
            se, dof = math.sqrt(cov[-1, -1]), pool
        else:  # the scale from the higher fit's own residuals
            dof = k - degree - 1
            se = math.sqrt(cov[-1, -1] * chi2 / dof)
        three_sigma = float(stats.t.ppf(stats.norm.cdf(3.0), dof))
        if abs(coef[-1]) <= three_sigma * se:
            return k
    return 0


def _powers(v: np.ndarray, degree: int) -> np.ndarray:
    """The design V, V^2, .. V^degree of a polynomial through the origin."""
    return np.column_stack([v**j for j in range(1, degree + 1)])


#: What each reported quantity is, written next to it in fits.csv (and docs/report.md),
#: with the paper's where they differ.
DEFINITIONS = {
    "V*": "mu_eff = V / V*: the inverse slope of a weighted line through the origin over "
          "the linear regime at the highest vibration (the paper's V*), sought among the "
          "lowest velocities with mu_eff <= 1/2 (V up to about V* / 2); a secant over the "
          "velocities fitted, so it includes the friction's own growth with V there (on "
          "the simulated rig 2-5 % below the V -> 0 slope for velocities up to 0.4 V*)",
    "V* (V -> 0)": "V* as the V -> 0 slope of mu_eff = V / V* + b V^2 over the lowest "
                   "velocities at the highest vibration that this quadratic fits (its "
                   "own range, not the linear regime's; unbiased by a mild curvature, "
                   "at the price of a larger error)",
    "beta": "d mu_eff / d ln V of a weighted line mu_eff = mu_eff(V0) + beta ln(V / V0) "
            "over the velocities named (the paper's beta, there from two velocities)",
    "mu_eff(V0)": "the same log law's value at V0, the geometric mean of the velocities "
                  "fitted (the paper's mu0 is the law's constant at an unstated V0)",
    "beta_est": "(mu_eff(V2) - mu_eff(V1)) / ln(V2 / V1) at the paper's 0.033 and 0.5 mm/s "
                "or the nearest measured (the paper's figure 5d)",
    "drive fraction": "the vibration level where the V -> 0 threshold of the wire vanishes: "
                      "each level's threshold mu_th from mu_eff = mu_th + c sqrt(V) at its "
                      "lowest velocities, then where a line through the thresholds "
                      "reaches 0 (the spring-block F_th = 1 - gamma)",
    "drive fraction at V": "the vibration level where mu_eff at one finite velocity falls "
                           "to its floor (not the V -> 0 threshold: too few velocities "
                           "per level to extrapolate)",
    "slope b": "dF_b / dD of F_b = a + b D, F_b = F(wire + bead) - F(wire) (the paper's "
               "'F_b grows linearly with D')",
    "intercept a": "F_b at D = 0 of the same line",
    "exponent p": "p of mu_eff = A D^p (-1: mu_eff ~ 1/D, the paper's geometrical "
                  "hardening)",
    "mu_eff": "mean over the repeats of a point with no steady pull",
}


def _row(fit: str, series: str, vib: str, vel: float, par: str, value: float, err: float,
         unit: str, n: int, rchi2: float = math.nan, p: float = math.nan,
         note: str = "") -> FitRow:
    return FitRow(fit, series, vib, vel, par, float(value), float(err), unit, int(n),
                  float(rchi2), float(p), note, DEFINITIONS.get(par, ""))


def _refused(fit: str, series: str, vib: str, vel: float, par: str, unit: str,
             why: str) -> FitRow:
    """A fit the design cannot support: no value, no error, and why."""
    return _row(fit, series, vib, vel, par, math.nan, math.nan, unit, 0,
                note=f"not fitted: {why}")


def _nearest(pts: Sequence[Point], target: float) -> Point:
    return min(pts, key=lambda p: abs(math.log(p.velocity_m_s / target)))


def _beta_est(series: str, vib: str, pts: Sequence[Point],
              linear_top: float | None = None) -> FitRow | None:
    """The paper's two-point slope; refused with one repeat (no scatter for its error)
    and where the lower velocity is inside the linear regime (``linear_top``: its highest
    velocity), where a slope in ln V is not a log hardening."""
    usable = [p for p in pts if math.isfinite(p.mu_eff)]
    if len(usable) < 2:
        return None
    lo = _nearest(usable, PAPER_BETA_VELOCITIES_M_S[0])
    hi = _nearest(usable, PAPER_BETA_VELOCITIES_M_S[1])
    if lo is hi:
        lo, hi = usable[0], usable[-1]
    if lo.velocity_m_s > hi.velocity_m_s:
        lo, hi = hi, lo
    if linear_top is not None and lo.velocity_m_s <= linear_top * (1 + VELOCITY_RTOL):
        return _refused("beta_est", series, vib, math.nan, "beta_est", "",
                        f"V = {mm_s(lo.velocity_m_s)} mm/s is in the linear regime "
                        "mu_eff = V / V*: a slope in ln V there is not a log hardening")
    w8 = run_scatter_weights(usable)
    if w8.pool_dof <= 0:
        return _refused("beta_est", series, vib, math.nan, "beta_est", "",
                        "one repeat per velocity: no scatter to give a two-point slope an "
                        "error")
    e = {id(p): float(x) for p, x in zip(usable, w8.e, strict=True)}
    est = beta_est(Estimate(lo.mu_eff, e[id(lo)], lo.count, ""),
                   Estimate(hi.mu_eff, e[id(hi)], hi.count, ""),
                   v_low_m_s=lo.velocity_m_s, v_high_m_s=hi.velocity_m_s)
    paper = (math.isclose(lo.velocity_m_s, PAPER_BETA_VELOCITIES_M_S[0], rel_tol=0.05)
             and math.isclose(hi.velocity_m_s, PAPER_BETA_VELOCITIES_M_S[1], rel_tol=0.05))
    note = (f"two-point slope between V = {mm_s(lo.velocity_m_s)} and "
            f"{mm_s(hi.velocity_m_s)} mm/s"
            + ("" if paper else " (the paper's 0.033 and 0.5 mm/s were not both measured)")
            + f"; error: 68.3 % interval (Student t, {w8.pool_dof} dof of the repeats)")
    return _row("beta_est", series, vib, math.nan, "beta_est", est.value,
                est.stderr * t_one_sigma(w8.pool_dof), "", min(lo.count, hi.count),
                note=note)


LEFT_OUT = "left out: not steady"


def fits(pts: Sequence[Point]) -> list[FitRow]:
    """Every fit the points allow (see the module doc); a fit the data cannot give is
    left out, and a row with ``note`` says why when the figure needs it.

    Points that are not steady are used by no fit: each has a `LEFT_OUT` row (its mu_eff,
    and why), and every fit row of its curve says how many were left out."""
    left_out = [p for p in pts if not p.steady]
    rows = _fits([p for p in pts if p.steady])
    for p in left_out:
        rows.append(_row(LEFT_OUT, p.series, p.vibration, p.velocity_m_s, "mu_eff",
                         p.mu_eff, p.mu_stderr, "", p.count,
                         note=p.note or "no steady pull; used by no fit"))
    if not left_out:
        return rows
    out: list[FitRow] = []
    for r in rows:
        mine = [p for p in left_out if _on_curve(r, p)]
        if r.fit != LEFT_OUT and mine:
            vs = ", ".join(mm_s(p.velocity_m_s) for p in mine)
            r = replace(r, note=(f"{r.note}; " if r.note else "") + f"{len(mine)} not-steady "
                        f"point(s) left out (V = {vs} mm/s)")
        out.append(r)
    return out


def _on_curve(row: FitRow, p: Point) -> bool:
    """Whether the fit of ``row`` would have used point ``p``."""
    if row.series == "bead":  # F_b and mu_eff against D at one vibration and velocity
        return (p.intruder == "bead" and p.vibration == row.vibration
                and math.isclose(p.velocity_m_s, row.velocity_m_s, rel_tol=VELOCITY_RTOL))
    return p.series == row.series and (not row.vibration or p.vibration == row.vibration)


LINEAR_FIT = "linear mu = V / V*"


LIMIT_FIT = "V -> 0 limit: mu = V / V* + b V^2"


LOG_FIT = "log mu = mu_eff(V0) + beta ln(V/V0)"


LOG_DECADES = 2.0  # physics.md: the log law holds over about two decades of V


MIN_LINEAR_VELOCITIES = 3  # two points lie on a line whatever the curve: nothing tested
#: The linear regime mu_eff = V / V* is the V << V* limit: it is sought only among the
#: lowest velocities whose mu_eff is at most this (V up to about V* / 2). Without a bound
#: the test alone decided on the noise: paper-wire's 1 mm/s point (mu_eff 1.3, its
#: curve 9 % above the V -> 0 slope) was kept in 43 of 80 simulated campaigns and cut in
#: 35, and V* jumped 1.1 % with it, so its error covered 59 %, not 68 % (docs/report.md,
#: "V*"). On the simulated rig the curve bends 5 % by 1/2.
LINEAR_MU_MAX = 0.5


def linear_candidates(tp: Sequence[Point]) -> list[Point]:
    """The lowest velocities of ``tp`` (sorted by V) up to the first whose mu_eff exceeds
    LINEAR_MU_MAX: where the linear regime and its V -> 0 limit are sought."""
    return list(takewhile(lambda p: p.mu_eff <= LINEAR_MU_MAX, tp))


def _linear_rows(top: str, tp: list[Point]) -> tuple[list[FitRow], float | None]:
    """V* and V* (V -> 0) of the highest level's points ``tp``, and the highest velocity
    of the linear regime (None when there is none: both refused, with the reason)."""

    def refused(why: str) -> tuple[list[FitRow], None]:
        return [_refused(LINEAR_FIT, "wire", top, math.nan, "V*", "m/s", why),
                _refused(LIMIT_FIT, "wire", top, math.nan, "V* (V -> 0)", "m/s", why)], None

    if not finite_mean(p.level for p in tp) > 0:
        return refused("the highest level is no vibration: no linear regime")
    if len(tp) < MIN_LINEAR_VELOCITIES:
        return refused(f"{len(tp)} velocities at the highest vibration: a linear regime "
                       f"needs {MIN_LINEAR_VELOCITIES} or more to be tested")
    low = linear_candidates(tp)
    if len(low) < MIN_LINEAR_VELOCITIES:
        return refused(f"no linear regime: {len(low)} of the {len(tp)} velocities at the "
                       f"highest vibration have mu_eff <= {LINEAR_MU_MAX:g} (the linear "
                       f"law is the V << V* limit), and a line needs "
                       f"{MIN_LINEAR_VELOCITIES} to be tested")
    k = linear_points(low)
    if k < MIN_LINEAR_VELOCITIES:
        why = ("even the 2 lowest velocities are not on a line through the origin" if k == 0
               else f"only the {k} lowest velocities are on a line through the origin, "
               "and the linearity of 2 points cannot be tested")
        return refused(f"no linear regime: {why}")
    v = np.array([p.velocity_m_s for p in tp[:k]])
    m = np.array([p.mu_eff for p in tp[:k]])
    w8 = run_scatter_weights(tp[:k])
    try:
        lf = fit_linear(v, m, w8.e)
        w8 = run_scatter_weights(tp[:k], model=v / lf.v_star_m_s)  # see `reweighted`
        lf = fit_linear(v, m, w8.e)
    except AnalysisError as exc:
        return refused(f"no linear regime: {exc}")
    scale, _, why = error_scale(lf.goodness.chi2, k - 1, w8.pool_dof)
    rchi2, p = goodness(lf.goodness.chi2, k - 1, w8.pool_dof)
    rng = _range_note(k, v, tp, low)
    rows = [_row(LINEAR_FIT, "wire", top, math.nan, "V*", lf.v_star_m_s,
                 lf.v_star_stderr * scale, "m/s", lf.n, rchi2, p,
                 f"{rng}; {why}")]
    # V* (V -> 0) only where the curve has a linear regime at all (with none, a quadratic
    # over the 3 lowest velocities, 1 residual dof, is no V -> 0 slope to trust: the one
    # such fit of the 40 physics-b coverage campaigns lay 3.5 sigma off), but over its own
    # range of the whole level: the quadratic takes up the bend LINEAR_MU_MAX keeps out,
    # and its own test held paper-wire at 7 velocities in all 80 campaigns
    rows.append(_limit_row(tp, top))
    return rows, float(v[-1])


def _range_note(k: int, v: np.ndarray, tp: Sequence[Point],
                low: Sequence[Point] | None = None) -> str:
    """Which velocities a fit of the highest level used, and why not more (``low``: the
    `linear_candidates` the fit was bounded to, if it was)."""
    cap = (f" (those above {mm_s(low[-1].velocity_m_s)} mm/s have mu_eff > "
           f"{LINEAR_MU_MAX:g})" if low is not None and len(low) < len(tp) else "")
    return (f"the {k} lowest velocities, {mm_s(v[0])} .. {mm_s(v[-1])} mm/s, of "
            f"{len(tp)} at the highest vibration{cap}")


def _fits(pts: Sequence[Point]) -> list[FitRow]:
    rows: list[FitRow] = []
    wire = curves(pts, "wire")
    levels = list(wire)
    linear_level, linear_top = None, None
    if levels:
        top = levels[-1]
        tp = [p for p in wire[top] if math.isfinite(p.mu_eff)]
        if tp:
            lin, linear_top = _linear_rows(top, tp)
            rows.extend(lin)
            linear_level = top if linear_top is not None else None
    for series in sorted({p.series for p in pts}):
        for vib, cp in curves(pts, series).items():
            cp = [p for p in cp if math.isfinite(p.mu_eff) and p.mu_eff > 0]
            if len(cp) >= 3 and not (series == "wire" and vib == linear_level):
                rows.extend(_log_rows(series, vib, cp))
            be = _beta_est(series, vib, cp, linear_top if vib == linear_level
                           and series == "wire" else None)
            if be is not None:
                rows.append(be)
    if len(levels) >= 4:  # a line and a floor need two levels each
        rows.extend(_vanishing_rows(wire))
    rows.extend(_diameter_fits(pts))
    return rows


MIN_LIMIT_VELOCITIES = 3  # two points lie on a quadratic through 0: nothing tested


def _limit_row(tp: Sequence[Point], vib: str) -> FitRow:
    """V* as the V -> 0 slope, with a quadratic term taking up the regime's curvature
    (weighted least squares, `reweighted`; unbiased by a mild hardening, at the price of
    a larger error; the error widened by `error_scale`), over the lowest velocities the
    quadratic fits (`regime_points`), not the linear regime's. On a curve that is not
    a quadratic the slope depends on the range; the linear test drops the top velocity
    of a curving regime in some campaigns and not in others (on the noise of that
    point), so over its range the fit measured another quantity from campaign to
    campaign. The quadratic's own test keeps the range where the noise-free fit has it
    (`tests/test_report_coverage.py::test_vstar_limit_keeps_its_range_on_a_log_bending_curve`)."""
    k = regime_points(tp, 2)
    if k < MIN_LIMIT_VELOCITIES:
        return _refused(LIMIT_FIT, "wire", vib, math.nan, "V* (V -> 0)", "m/s",
                        f"not even the {MIN_LIMIT_VELOCITIES} lowest velocities are on a "
                        "quadratic through the origin")
    pts = tp[:k]
    v = np.array([p.velocity_m_s for p in pts])
    m = np.array([p.mu_eff for p in pts])
    coef, cov, chi2, w8 = reweighted(pts, _powers(v, 2), m, run_scatter_weights(pts))
    a, sa = float(coef[0]), math.sqrt(float(cov[0, 0]))
    dof_fit = v.size - 2
    scale, _, why = error_scale(chi2, dof_fit, w8.pool_dof)
    rchi2, p = goodness(chi2, dof_fit, w8.pool_dof)
    vstar = 1.0 / a if a > 0 else math.nan
    rng = _range_note(k, v, tp)
    return _row(LIMIT_FIT, "wire", vib, math.nan, "V* (V -> 0)", vstar,
                scale * sa / a**2 if a > 0 else math.nan, "m/s", v.size, rchi2, p,
                f"{rng}; b = {float(coef[1]):.3g} ± {scale * math.sqrt(float(cov[1, 1])):.2g} "
                f"s^2/m^2; {why}")


def _log_rows(series: str, vib: str, cp: Sequence[Point]) -> list[FitRow]:
    """mu_eff(V0) and beta over all velocities, and over the top LOG_DECADES decades; the
    errors widened by `error_scale` (repeats and residuals)."""
    rows: list[FitRow] = []
    vmax = max(p.velocity_m_s for p in cp)
    for label, sel in (("all velocities", list(cp)),
                       (f"top {LOG_DECADES:g} decades", [p for p in cp if p.velocity_m_s
                                                         >= vmax / 10**LOG_DECADES * 0.999])):
        if len(sel) < 3 or (label != "all velocities" and len(sel) == len(cp)):
            continue
        w8 = run_scatter_weights(sel)
        vs, ms = np.array([p.velocity_m_s for p in sel]), np.array([p.mu_eff for p in sel])
        try:
            lg = fit_log(vs, ms, w8.e)
            fitted = lg.mu0 + lg.beta * np.log(vs / lg.v0_m_s)
            if np.all(fitted > 0):  # see `reweighted`
                w8 = run_scatter_weights(sel, model=fitted)
                lg = fit_log(vs, ms, w8.e)
        except AnalysisError:
            continue
        dof_fit = lg.n - 2
        scale, _, why = error_scale(lg.goodness.chi2, dof_fit, w8.pool_dof)
        rchi2, p = goodness(lg.goodness.chi2, dof_fit, w8.pool_dof)
        note = (f"{label}: {mm_s(sel[0].velocity_m_s)} .. {mm_s(sel[-1].velocity_m_s)} mm/s; "
                f"V0 = {mm_s(lg.v0_m_s)} mm/s fixed (geometric mean); "
                + why)
        fit = f"{LOG_FIT}, {label}"
        rows.append(_row(fit, series, vib, math.nan, "beta", lg.beta,
                         lg.beta_stderr * scale, "", lg.n, rchi2, p, note))
        rows.append(_row(fit, series, vib, math.nan, "mu_eff(V0)", lg.mu0,
                         lg.mu0_stderr * scale, "", lg.n, rchi2, p, note))
    return rows


VANISHING_FIT = "threshold vanishing"


SQRT_VELOCITIES = 3  # the lowest velocities of a level that give its V -> 0 threshold


def _threshold(cp: Sequence[Point]) -> tuple[float, float, int] | None:
    """(mu_th, its error, pool dof) of one level: mu_eff = mu_th + c sqrt(V) over its
    SQRT_VELOCITIES lowest velocities (the spring-block model's approach to its threshold:
    <F~> - (1 - gamma) grows like sqrt(V~)); None with fewer than 2 velocities."""
    low = [p for p in cp if math.isfinite(p.mu_eff)][:SQRT_VELOCITIES]
    if len({round(p.velocity_m_s, 12) for p in low}) < 2:
        return None
    w8 = run_scatter_weights(low)
    s = np.sqrt(np.array([p.velocity_m_s for p in low]))
    m = np.array([p.mu_eff for p in low])
    coef, cov, chi2 = wls(line_design(s), m, w8.e)
    scale, dof, _ = error_scale(chi2, len(low) - 2, w8.pool_dof)
    return float(coef[0]), scale * math.sqrt(float(cov[0, 0])), dof


def _vanishing_from_thresholds(lv: np.ndarray, ths: Sequence[tuple[float, float, int]],
                               n_levels: int) -> FitRow:
    """The falling branch: from the lowest level up, the levels whose threshold is present
    (above 2 of its sigmas) and falls; a weighted line through them, extrapolated to 0
    (the spring-block F_th = 1 - gamma, gamma proportional to the drive). The levels
    beyond only show that it has vanished: the sqrt(V) extrapolation of a linear curve is
    near 0 with a tiny absolute error, which would pin any line through it."""
    mu = np.array([t[0] for t in ths])
    err = np.array([t[1] for t in ths])
    if not np.all(np.isfinite(err) & (err > 0)):
        return _refused(VANISHING_FIT, "wire", "", math.nan, "drive fraction", "",
                        "the thresholds' errors are unknown (one repeat and no residual "
                        "degree of freedom per level)")
    branch: list[int] = []
    for i in np.argsort(lv, kind="stable"):
        present = mu[i] > 2 * err[i]
        falls = not branch or mu[i] < mu[branch[-1]] + 2 * math.hypot(err[i],
                                                                      err[branch[-1]])
        if not (present and falls):
            break
        branch.append(int(i))
    if len(branch) < 2:
        return _refused(VANISHING_FIT, "wire", "", math.nan, "drive fraction", "",
                        f"{len(branch)} level(s) with a threshold: a line needs 2")
    coef, cov, chi2 = wls(line_design(lv[branch]), mu[branch], err[branch])
    a, b = float(coef[0]), float(coef[1])
    if not b < 0:
        return _refused(VANISHING_FIT, "wire", "", math.nan, "drive fraction", "",
                        "the threshold does not fall with the vibration")
    x0 = -a / b
    grad = np.array([-1.0 / b, a / b**2])
    dof_fit = len(branch) - 2
    scale = math.sqrt(chi2 / dof_fit) if dof_fit > 0 and chi2 > dof_fit else 1.0
    beyond = n_levels - len(branch)
    return _row(VANISHING_FIT, "wire", "", math.nan, "drive fraction", x0,
                scale * math.sqrt(max(float(grad @ cov @ grad), 0.0)), "", len(branch),
                chi2 / dof_fit if dof_fit > 0 else math.nan,
                note=f"V -> 0 thresholds mu_eff = mu_th + c sqrt(V) over the "
                f"{SQRT_VELOCITIES} lowest velocities of each level; a line through the "
                f"{len(branch)} lowest levels, where it is present and falls, extrapolated "
                f"to 0 ({beyond} level(s) beyond show none"
                + ("; beyond the levels measured" if beyond == 0 else "")
                + "); error: delta method on the thresholds' errors (Student t of their "
                "repeats), widened by the line's residuals")


def _vanishing_rows(wire: dict[str, list[Point]]) -> list[FitRow]:
    """The level where the V -> 0 threshold vanishes (see DEFINITIONS): each level's
    threshold extrapolated with sqrt(V), then `_vanishing_from_thresholds`; without 2
    velocities per level, the finite-V level, named so."""
    levels = list(wire)
    lv = np.array([finite_mean(p.level for p in wire[v]) for v in levels])
    ths = [_threshold(wire[v]) for v in levels]
    if all(t is not None for t in ths):
        return [_vanishing_from_thresholds(lv, ths, len(levels))]  # type: ignore[arg-type]
    lows = [wire[v][0] for v in levels]
    if not all(math.isclose(p.velocity_m_s, lows[0].velocity_m_s, rel_tol=VELOCITY_RTOL)
               for p in lows):
        short = [v for v, t in zip(levels, ths, strict=True) if t is None]
        return [_refused(VANISHING_FIT, "wire", "", math.nan, "drive fraction", "",
                         f"vibration {', '.join(short)}: fewer than 2 steady velocities, "
                         "so no V -> 0 threshold there, and the levels' lowest velocities "
                         "differ, so no finite-V level either")]
    w8 = run_scatter_weights(lows)
    if w8.pool_dof <= 0:
        return [_refused(VANISHING_FIT, "wire", "", lows[0].velocity_m_s,
                         "drive fraction at V", "", "one velocity per level and one repeat: "
                         "no V -> 0 extrapolation and no scatter for an error")]
    try:
        tv = threshold_vanishing(lv, np.array([p.mu_eff for p in lows]), w8.e)
    except AnalysisError:
        return []
    if not tv.found:
        return []
    return [_row(VANISHING_FIT + " at a finite V", "wire", "", lows[0].velocity_m_s,
                 "drive fraction at V", tv.level, tv.level_stderr * t_one_sigma(w8.pool_dof),
                 "", len(tv.used), note=f"at V = {mm_s(lows[0].velocity_m_s)} mm/s, NOT the "
                 "V -> 0 threshold (one velocity per level): higher than it; " + tv.method)]


def _bead_cov(group: Sequence[Point], wire: Point | None) -> tuple[np.ndarray, int]:
    """Covariance of F_b over the diameters of one (vibration, V), and its pool dof: each
    bead point's run scatter on the diagonal, plus the wire partner's error in every
    element (common to every F_b = F(wire + bead) - F(wire)). The scatter is one relative
    run scatter pooled over the bead points and the wire's (the run scatter of a total
    force): the wire's own 3 repeats would give its error to 50 % only."""
    members = [*group, *([wire] if wire is not None and wire.count > 1 else [])]
    w8 = run_scatter_weights(members, "force_n", "force_rms")
    cov = np.diag(w8.e[:len(group)] ** 2)
    if len(members) > len(group):
        cov = cov + w8.e[-1] ** 2
    return cov, w8.pool_dof


def _diameter_fits(pts: Sequence[Point]) -> list[FitRow]:
    """F_b = a + b D and mu_eff = A D^p per (vibration, V), by generalised least squares:
    the wire partner's error is common to every F_b of the group (it moves a, hardly b),
    the bead pulls' scatter is pooled over the group; the errors widened by
    `error_scale` (repeats and residuals)."""
    rows: list[FitRow] = []
    beads = [p for p in pts if p.intruder == "bead" and math.isfinite(p.bead_force_n)]
    wires = [p for p in pts if p.intruder == "wire"]
    keys = sorted({(p.vibration, p.velocity_m_s) for p in beads}, key=lambda k: (k[0], k[1]))
    seen: set[tuple[str, float]] = set()
    for vib, vel in keys:
        key = (vib, round(vel, 12))
        if key in seen:
            continue
        seen.add(key)
        group = sorted((p for p in beads if p.vibration == vib and math.isclose(
            p.velocity_m_s, vel, rel_tol=VELOCITY_RTOL)), key=lambda p: p.bead_diameter_m)
        nd = len({p.bead_diameter_m for p in group})
        if nd < 2:
            continue
        fit = "F_b = a + b D"
        if nd < 3:
            rows.append(_refused(fit, "bead", vib, vel, "slope b", "N/m",
                                 "2 diameters: a line through 2 points has no residual and "
                                 "its linearity cannot be tested"))
            continue
        wire = next((w for w in wires if w.vibration == vib and math.isclose(
            w.velocity_m_s, vel, rel_tol=VELOCITY_RTOL)), None)
        cov, pool = _bead_cov(group, wire)
        d = np.array([p.bead_diameter_m for p in group])
        fb = np.array([p.bead_force_n for p in group])
        coef, c, chi2 = gls(line_design(d), fb, cov)
        dof_fit = d.size - 2
        scale, _, why = error_scale(chi2, dof_fit, pool)
        rchi2, pv = goodness(chi2, dof_fit, pool)
        lin = _linearity(d, fb, cov, pool)
        note = f"{nd} diameters; {lin}; {why}"
        rows.append(_row(fit, "bead", vib, vel, "slope b", coef[1],
                         scale * math.sqrt(c[1, 1]), "N/m", d.size, rchi2, pv, note))
        rows.append(_row(fit, "bead", vib, vel, "intercept a", coef[0],
                         scale * math.sqrt(c[0, 0]), "N", d.size, rchi2, pv, note))
        mu = np.array([p.mu_eff for p in group])
        if not np.all(mu > 0) or not np.all(fb > 0):
            continue
        lcov = cov / np.outer(fb, fb)  # mu_eff is F_b times a factor per point
        lc, lcc, lchi2 = gls(line_design(np.log(d)), np.log(mu), lcov)
        scale, _, why = error_scale(lchi2, dof_fit, pool)
        rchi2, pv = goodness(lchi2, dof_fit, pool)
        rows.append(_row("mu_eff = A D^p", "bead", vib, vel, "exponent p", lc[1],
                         scale * math.sqrt(lcc[1, 1]), "", d.size, rchi2, pv,
                         f"{nd} diameters; p = -1 is mu_eff ~ 1/D (F_b linear in D through "
                         f"the origin); {why}"))
    return rows


def _linearity(d: np.ndarray, fb: np.ndarray, cov: np.ndarray, pool: int) -> str:
    """Whether F_b needs a quadratic term in D (t test, from 4 diameters)."""
    if np.unique(d).size < 4:
        return "linearity not tested (< 4 diameters)"
    coef, c, chi2 = gls(np.column_stack([np.ones_like(d), d, d * d]), fb, cov)
    scale, dof, _ = error_scale(chi2, d.size - 3, pool)
    if not dof > 0:
        return "linearity not tested (no degree of freedom)"
    t = float(coef[2]) / (math.sqrt(float(c[2, 2])) * scale / t_one_sigma(dof))
    p = float(2 * stats.t.sf(abs(t), dof))
    return (f"linear (quadratic term not significant, p = {p:.2g})" if p > 0.05
            else f"NOT linear (quadratic term significant, p = {p:.2g})")
