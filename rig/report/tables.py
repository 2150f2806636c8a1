"""Per-unit records -> points over repeats -> fits, and their CSV tables.

- `points`: one `Point` per (intruder, vibration, velocity): mean, rms (the paper's error
  bar) and standard error of the force and of mu_eff; for a bead, F_b = F(wire + bead) -
  F(wire) paired with the wire's point at the same vibration and velocity, and its
  mu_eff = F_b / (pi D^2) / P(h).
- Steadiness: a pull whose force never reached a steady state (`PullRecord.steady` False)
  is left out of its point's mean when the point has a steady pull; a point with no
  steady pull is averaged over its pulls and marked not steady (``steady`` False, a
  bead point also when its wire partner is): the figures draw it hollow and grey, and
  `fits` leaves it out of every fit and says so (one "left out" row per point, and the
  note of each fit on that curve).
- `fits`: V* of the wire's linear regime at the maximal vibration, mu0 and beta of the
  logarithmic regime per vibration level, beta_est from two velocities, the vibration
  level at which the wire's threshold vanishes, F_b against D (slope, linearity) and
  mu_eff against D (power law) per vibration and velocity.

Fit weights: the standard errors of the points from the scatter pooled over the curve
(`pooled_stderr`, relative model), since the rms of 3-5 repeats is itself uncertain by
35-50 %; a point's own error when no repeats exist. That pool has few degrees of freedom
(6 for 3 repeats at 3 velocities), so V* and V* (V -> 0) get `error_scale`: the scatter
pooled with the fit's residuals and a Student-t 68.3 % interval (docs/report.md has the
coverage measured over seeds).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np
from scipy import stats

from rig.analysis import (
    AnalysisError,
    Estimate,
    PointStats,
    Repeat,
    aggregate,
    bead_mu,
    beta_est,
    fit_force_vs_diameter,
    fit_linear,
    fit_log,
    fit_power_law,
    pooled_stderr,
    threshold_vanishing,
)
from rig.analysis.fits import PAPER_BETA_VELOCITIES_M_S
from rig.config import STANDARD_GRAVITY
from rig.report import columns
from rig.report.runs import Campaign, PullRecord

VELOCITY_RTOL = 1e-3  # pulls at one planned velocity differ only by the stage's quantisation
LINEAR_P_MIN = 1e-3  # a linear-regime fit worse than this (chi^2 p-value) is too long


@dataclass(frozen=True)
class Point:
    """One (intruder, vibration, velocity) over its repeats; SI units, NaN when absent."""

    series: str
    intruder: str
    bead_diameter_m: float
    vibration: str
    level: float  # drive fraction 0..1 (mean over the pulls)
    velocity_m_s: float
    count: int
    n_not_steady: int
    force_n: float
    force_rms: float
    force_stderr: float
    mu_eff: float
    mu_rms: float
    mu_stderr: float
    bead_force_n: float
    bead_force_rms: float
    bead_force_stderr: float
    lid_height_m: float
    pressure_pa: float
    units: str  # the unit ids, ";"-separated
    steady: bool = True  # False: no pull of the point reached a steady state
    note: str = ""  # which pulls were left out of the mean, or why the point is not steady


@dataclass(frozen=True)
class FitRow:
    """One fitted parameter: ``fit`` names the model, ``series``/``vibration``/``velocity``
    the data it was fitted on."""

    fit: str
    series: str
    vibration: str
    velocity_m_s: float
    parameter: str
    value: float
    stderr: float
    unit: str
    n: int
    reduced_chi2: float
    p_value: float
    note: str


def _members(pulls: Sequence[PullRecord], p: PointStats) -> list[PullRecord]:
    return [r for r in pulls if r.series == p.intruder and r.vibration == p.vibration
            and math.isclose(r.velocity_m_s, p.velocity_m_s, rel_tol=VELOCITY_RTOL)]


def _nanmean(values: Iterable[float]) -> float:
    a = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return float(a.mean()) if a.size else math.nan


def _steady_pulls(pulls: Sequence[PullRecord]) -> list[PullRecord]:
    """The pulls the points average: per (intruder, vibration, velocity) the steady ones,
    or all of them when none is steady (the point is then marked not steady)."""
    groups = aggregate((Repeat(r.series, r.vibration, r.velocity_m_s, 0.0) for r in pulls),
                       velocity_rtol=VELOCITY_RTOL)
    keep: dict[int, PullRecord] = {}
    for g in groups:
        mem = _members(pulls, g)
        for r in [r for r in mem if r.steady] or mem:
            keep[id(r)] = r
    return [r for r in pulls if id(r) in keep]


def _steadiness_note(mem: Sequence[PullRecord], used: Sequence[PullRecord]) -> str:
    bad = [r for r in mem if not r.steady]
    if not bad:
        return ""
    if len(bad) == len(mem):
        why = "; ".join(dict.fromkeys(r.note or "not steady" for r in bad))
        return (f"NOT steady: none of its {len(mem)} pull(s) reached a steady state "
                f"({why}); left out of the fits")
    return (f"{len(bad)} of {len(mem)} pulls not steady, left out of the mean: "
            + ", ".join(r.unit_id for r in bad))


def points(campaign: Campaign) -> list[Point]:
    """Aggregate the campaign's pulls over repeats (see the module doc)."""
    every = campaign.pulls
    pulls = _steady_pulls(every)
    forces = aggregate(
        (Repeat(r.series, r.vibration, r.velocity_m_s, r.force_n, r.force_stderr)
         for r in pulls), velocity_rtol=VELOCITY_RTOL)
    mus = {(m.intruder, m.vibration, round(m.velocity_m_s, 12)): m for m in aggregate(
        (Repeat(r.series, r.vibration, r.velocity_m_s, r.mu_eff, r.mu_stderr)
         for r in pulls if r.intruder != "bead"), velocity_rtol=VELOCITY_RTOL)}
    wire = [f for f in forces if f.intruder == "wire"]
    wire_steady = {(w.vibration, round(w.velocity_m_s, 12)):
                   any(r.steady for r in _members(pulls, w)) for w in wire}
    out: list[Point] = []
    for f in forces:
        mem = _members(pulls, f)
        everyone = _members(every, f)
        first = mem[0]
        steady = any(r.steady for r in mem)
        note = _steadiness_note(everyone, mem)
        lid = _nanmean(r.lid_height_m for r in mem)
        pres = _nanmean(r.pressure_pa for r in mem)
        mu = mus.get((f.intruder, f.vibration, round(f.velocity_m_s, 12)))
        mu_v, mu_r, mu_s = (mu.mean, mu.rms, mu.stderr) if mu is not None else (math.nan,) * 3
        fb = fb_r = fb_s = math.nan
        if first.intruder == "bead":
            partner = next((w for w in wire if w.vibration == f.vibration and math.isclose(
                w.velocity_m_s, f.velocity_m_s, rel_tol=VELOCITY_RTOL)), None)
            if partner is not None:
                fb = f.mean - partner.mean
                fb_r = math.hypot(f.rms, partner.rms)
                fb_s = math.hypot(f.stderr, partner.stderr)
                phi = _nanmean(r.phi for r in mem)
                est = bead_mu(Estimate(fb, fb_s, float(f.count), "F_b"), first.bead_diameter_m,
                              campaign.cell, phi=phi if math.isfinite(phi) else None)
                mu_v, mu_s = est.value, est.stderr
                mu_r = fb_r * (est.value / fb) if fb != 0 else math.nan
                if not wire_steady[(partner.vibration, round(partner.velocity_m_s, 12))]:
                    steady = False
                    note = "; ".join(filter(None, [
                        note, "NOT steady: its wire-alone partner point (F_b = F(wire + "
                        "bead) - F(wire)) has no steady pull; left out of the fits"]))
        out.append(Point(
            series=f.intruder, intruder=first.intruder, bead_diameter_m=first.bead_diameter_m,
            vibration=str(f.vibration), level=_nanmean(r.drive_fraction for r in mem),
            velocity_m_s=f.velocity_m_s, count=f.count,
            n_not_steady=sum(1 for r in everyone if not r.steady), force_n=f.mean,
            force_rms=f.rms, force_stderr=f.stderr, mu_eff=mu_v, mu_rms=mu_r, mu_stderr=mu_s,
            bead_force_n=fb, bead_force_rms=fb_r, bead_force_stderr=fb_s, lid_height_m=lid,
            pressure_pa=pres, units=";".join(r.unit_id for r in mem), steady=steady,
            note=note,
        ))
    return out


def curves(pts: Sequence[Point], series: str) -> dict[str, list[Point]]:
    """The points of one intruder series per vibration level, sorted by velocity, the
    levels in increasing drive."""
    by: dict[str, list[Point]] = {}
    for p in pts:
        if p.series == series:
            by.setdefault(p.vibration, []).append(p)
    for v in by.values():
        v.sort(key=lambda p: p.velocity_m_s)
    return dict(sorted(by.items(), key=lambda kv: (_nanmean(p.level for p in kv[1]), kv[0])))


def _errors(pts: Sequence[Point]) -> np.ndarray:
    """Fit errors of the points' mu_eff: pooled scatter, else each point's own stderr."""
    stats = [PointStats(p.series, p.vibration, p.velocity_m_s, p.mu_eff, p.mu_rms,
                        p.mu_stderr, p.count) for p in pts]
    pooled = pooled_stderr(stats, model="relative")
    own = np.array([p.mu_stderr for p in pts], dtype=float)
    return np.where(np.isfinite(pooled), pooled, own)


ONE_SIGMA = float(stats.norm.cdf(1.0))  # 0.8413: the upper end of a 68.3 % interval


def _pool_dof(pts: Sequence[Point]) -> int:
    """Degrees of freedom of the scatter `_errors` pools: sum of (repeats - 1)."""
    return sum(p.count - 1 for p in pts if p.count > 1 and math.isfinite(p.mu_rms)
               and math.isfinite(p.mu_eff) and p.mu_eff != 0)


def error_scale(chi2: float, dof_fit: int, pool_dof: int) -> tuple[float, int]:
    """Factor on the errors of a fit weighted with `_errors`, and its degrees of freedom.

    The pooled scatter of 3 repeats at 3 velocities has 6 degrees of freedom: a fit that
    takes it as exact states errors whose 1-sigma interval covers the truth 64 % of the
    time, not 68 % (Student t), and ignores what the residuals about the fit say. So the
    variance is pooled over both, the repeats about their means and the means about the
    fit, (pool_dof + chi2) / (pool_dof + dof_fit) in units of the pooled one, and the
    error is widened to the 68.3 % quantile of Student's t with that many degrees of
    freedom (1.07 for 8, 1.02 for 32). Without a pool (single pulls, own errors) it is 1.
    """
    if pool_dof <= 0 or not math.isfinite(chi2):
        return 1.0, max(dof_fit, 0)
    dof = pool_dof + max(dof_fit, 0)
    variance = (pool_dof + chi2) / dof
    return math.sqrt(variance) * float(stats.t.ppf(ONE_SIGMA, dof)), dof


def linear_points(pts: Sequence[Point]) -> int:
    """How many of the lowest velocities are in the linear regime mu = V / V*: the most
    (at least 2) that a line through the origin fits with neither a chi^2 p-value below
    LINEAR_P_MIN nor, from 3 points, a quadratic term (mu = a V + b V^2) beyond 3 sigma;
    0 when not even the 2 lowest fit. The thresholds are loose on purpose: a test at 5 %
    would cut a truly linear curve every twentieth campaign.

    The errors are pooled from few repeats, so the chi^2 is judged against its F
    distribution and the quadratic term against Student's t with the pool's degrees of
    freedom: as plain chi^2 and normal tests they cut a truly linear short campaign
    (3 repeats at 3 velocities) 1.4 % of the time instead of 0.1 %."""
    v = np.array([p.velocity_m_s for p in pts])
    m = np.array([p.mu_eff for p in pts])
    e = _errors(pts)
    pool = _pool_dof(pts)
    three_sigma = float(stats.t.ppf(stats.norm.cdf(3.0), pool)) if pool > 0 else 3.0
    for k in range(len(pts), 1, -1):
        try:
            lf = fit_linear(v[:k], m[:k], e[:k])
        except AnalysisError:
            continue
        g = lf.goodness
        p_fit = (float(stats.f.sf(g.chi2 / g.dof, g.dof, pool)) if pool > 0 and g.dof > 0
                 else g.p_value)
        if not p_fit >= LINEAR_P_MIN:
            continue
        if k == 2:
            return k
        w = 1.0 / e[:k]
        design = np.column_stack([v[:k], v[:k] ** 2]) * w[:, None]
        coef, *_ = np.linalg.lstsq(design, m[:k] * w, rcond=None)
        cov = np.linalg.inv(design.T @ design)
        if abs(coef[1]) <= three_sigma * math.sqrt(cov[1, 1]):
            return k
    return 0


def mm_s(v: float) -> str:
    """A velocity in m/s written in mm/s, as every note and figure gives it."""
    return f"{float(v) * 1e3:.3g}"


def _row(fit: str, series: str, vib: str, vel: float, par: str, value: float, err: float,
         unit: str, n: int, rchi2: float = math.nan, p: float = math.nan,
         note: str = "") -> FitRow:
    return FitRow(fit, series, vib, vel, par, float(value), float(err), unit, int(n),
                  float(rchi2), float(p), note)


def _nearest(pts: Sequence[Point], target: float) -> Point:
    return min(pts, key=lambda p: abs(math.log(p.velocity_m_s / target)))


def _beta_est(series: str, vib: str, pts: Sequence[Point]) -> FitRow | None:
    usable = [p for p in pts if math.isfinite(p.mu_eff)]
    if len(usable) < 2:
        return None
    lo = _nearest(usable, PAPER_BETA_VELOCITIES_M_S[0])
    hi = _nearest(usable, PAPER_BETA_VELOCITIES_M_S[1])
    if lo is hi:
        lo, hi = usable[0], usable[-1]
    if lo.velocity_m_s > hi.velocity_m_s:
        lo, hi = hi, lo
    err = _errors(usable)
    e = {id(p): float(x) for p, x in zip(usable, err, strict=True)}
    est = beta_est(Estimate(lo.mu_eff, e[id(lo)], lo.count, ""),
                   Estimate(hi.mu_eff, e[id(hi)], hi.count, ""),
                   v_low_m_s=lo.velocity_m_s, v_high_m_s=hi.velocity_m_s)
    paper = (math.isclose(lo.velocity_m_s, PAPER_BETA_VELOCITIES_M_S[0], rel_tol=0.05)
             and math.isclose(hi.velocity_m_s, PAPER_BETA_VELOCITIES_M_S[1], rel_tol=0.05))
    note = (f"two-point slope between V = {mm_s(lo.velocity_m_s)} and "
            f"{mm_s(hi.velocity_m_s)} mm/s"
            + ("" if paper else " (the paper's 0.033 and 0.5 mm/s were not both measured)"))
    return _row("beta_est", series, vib, math.nan, "beta_est", est.value, est.stderr, "",
                min(lo.count, hi.count), note=note)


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


def _fits(pts: Sequence[Point]) -> list[FitRow]:
    rows: list[FitRow] = []
    wire = curves(pts, "wire")
    levels = list(wire)
    if levels:
        top = levels[-1]
        tp = [p for p in wire[top] if math.isfinite(p.mu_eff)]
        k = linear_points(tp) if _nanmean(p.level for p in tp) > 0 else 0
        lf = None
        if k >= 2:
            v = np.array([p.velocity_m_s for p in tp[:k]])
            m = np.array([p.mu_eff for p in tp[:k]])
            e = _errors(tp)[:k]
            try:
                lf = fit_linear(v, m, e)
            except AnalysisError as exc:
                lf = None
                rows.append(_row(LINEAR_FIT, "wire", top, math.nan, "V*", math.nan,
                                 math.nan, "m/s", 0, note=f"no linear regime: {exc}"))
        if k >= 2 and lf is not None:
            g = lf.goodness
            pool = _pool_dof(tp)
            scale, dof = error_scale(g.chi2, g.dof, pool)
            rng = (f"the {k} lowest velocities, {mm_s(v[0])} .. {mm_s(v[-1])} mm/s, of {len(tp)} "
                   "at the highest vibration")
            err_note = (f"; error: 68.3 % interval (Student t, {dof} dof: scatter of the "
                        "repeats and about the line)" if pool > 0 else "")
            rows.append(_row(LINEAR_FIT, "wire", top, math.nan, "V*", lf.v_star_m_s,
                             lf.v_star_stderr * scale, "m/s", lf.n, g.reduced_chi2,
                             g.p_value, rng + err_note))
            if k >= 3:
                rows.append(_limit_row(v, m, e, top, rng, pool))
        elif k < 2 and tp:
            rows.append(_row(LINEAR_FIT, "wire", top, math.nan, "V*", math.nan,
                             math.nan, "m/s", 0,
                             note="the highest level is no vibration: no linear regime"
                             if not _nanmean(p.level for p in tp) > 0
                             else "fewer than 2 velocities at the highest vibration"
                             if len(tp) < 2 else "no linear regime: even the 2 lowest "
                             "velocities are not on a line through the origin"))
        linear_level = top if k >= 2 and lf is not None else None
    else:
        linear_level = None
    for series in sorted({p.series for p in pts}):
        for vib, cp in curves(pts, series).items():
            cp = [p for p in cp if math.isfinite(p.mu_eff) and p.mu_eff > 0]
            if len(cp) >= 3 and not (series == "wire" and vib == linear_level):
                rows.extend(_log_rows(series, vib, cp))
            be = _beta_est(series, vib, cp)
            if be is not None:
                rows.append(be)
    if len(levels) >= 4:  # a line and a floor need two levels each
        lows = [wire[v][0] for v in levels]
        if all(math.isclose(p.velocity_m_s, lows[0].velocity_m_s, rel_tol=VELOCITY_RTOL)
               for p in lows):
            try:
                tv = threshold_vanishing(np.array([p.level for p in lows]),
                                         np.array([p.mu_eff for p in lows]),
                                         _errors(lows))
                rows.append(_row("threshold vanishing", "wire", "", lows[0].velocity_m_s,
                                 "drive fraction", tv.level, tv.level_stderr, "", len(tv.used),
                                 note=tv.method + (" (extrapolated)" if tv.extrapolated
                                                   else "") if tv.found else tv.method))
            except AnalysisError:
                pass
    rows.extend(_diameter_fits(pts))
    return rows


LINEAR_FIT = "linear mu = V / V*"
LIMIT_FIT = "V -> 0 limit: mu = V / V* + b V^2"
LOG_FIT = "log mu = mu0 + beta ln(V/V0)"
LOG_DECADES = 2.0  # physics.md: the log law holds over about two decades of V


def _limit_row(v: np.ndarray, m: np.ndarray, e: np.ndarray, vib: str, rng: str,
               pool_dof: int = 0) -> FitRow:
    """V* as the V -> 0 slope, with a quadratic term taking up the regime's curvature
    (weighted least squares; unbiased by a mild hardening, at the price of a larger error;
    the error widened by `error_scale`)."""
    w = 1.0 / e
    design = np.column_stack([v, v**2]) * w[:, None]
    coef, *_ = np.linalg.lstsq(design, m * w, rcond=None)
    cov = np.linalg.inv(design.T @ design)
    a, sa = float(coef[0]), math.sqrt(float(cov[0, 0]))
    resid = (m - (coef[0] * v + coef[1] * v**2)) / e
    chi2 = float(np.sum(resid**2))
    dof = v.size - 2
    p = float(stats.chi2.sf(chi2, dof)) if dof > 0 else math.nan
    vstar = 1.0 / a if a > 0 else math.nan
    scale, _ = error_scale(chi2, dof, pool_dof)
    return _row(LIMIT_FIT, "wire", vib, math.nan, "V* (V -> 0)", vstar,
                scale * sa / a**2 if a > 0 else math.nan, "m/s", v.size,
                chi2 / dof if dof > 0 else math.nan, p, rng + "; b = "
                f"{float(coef[1]):.3g} ± {math.sqrt(float(cov[1, 1])):.2g} s^2/m^2")


def _log_rows(series: str, vib: str, cp: Sequence[Point]) -> list[FitRow]:
    """mu0 and beta over all velocities, and over the top LOG_DECADES decades."""
    rows: list[FitRow] = []
    vmax = max(p.velocity_m_s for p in cp)
    for label, sel in (("all velocities", list(cp)),
                       (f"top {LOG_DECADES:g} decades", [p for p in cp if p.velocity_m_s
                                                         >= vmax / 10**LOG_DECADES * 0.999])):
        if len(sel) < 3 or (label != "all velocities" and len(sel) == len(cp)):
            continue
        try:
            lg = fit_log(np.array([p.velocity_m_s for p in sel]),
                         np.array([p.mu_eff for p in sel]), _errors(sel))
        except AnalysisError:
            continue
        g = lg.goodness
        note = (f"{label}: {mm_s(sel[0].velocity_m_s)} .. {mm_s(sel[-1].velocity_m_s)} mm/s; "
                f"V0 = {mm_s(lg.v0_m_s)} mm/s fixed (geometric mean)")
        fit = f"{LOG_FIT}, {label}"
        rows.append(_row(fit, series, vib, math.nan, "beta", lg.beta, lg.beta_stderr, "",
                         lg.n, g.reduced_chi2, g.p_value, note))
        rows.append(_row(fit, series, vib, math.nan, "mu0", lg.mu0, lg.mu0_stderr, "", lg.n,
                         g.reduced_chi2, g.p_value, note))
    return rows


def _diameter_fits(pts: Sequence[Point]) -> list[FitRow]:
    rows: list[FitRow] = []
    beads = [p for p in pts if p.intruder == "bead" and math.isfinite(p.bead_force_n)]
    keys = sorted({(p.vibration, p.velocity_m_s) for p in beads}, key=lambda k: (k[0], k[1]))
    seen: set[tuple[str, float]] = set()
    for vib, vel in keys:
        key = (vib, round(vel, 12))
        if key in seen:
            continue
        seen.add(key)
        group = sorted((p for p in beads if p.vibration == vib and math.isclose(
            p.velocity_m_s, vel, rel_tol=VELOCITY_RTOL)), key=lambda p: p.bead_diameter_m)
        if len({p.bead_diameter_m for p in group}) < 2:
            continue
        d = np.array([p.bead_diameter_m for p in group])
        fb = np.array([p.bead_force_n for p in group])
        fe = np.array([p.bead_force_stderr for p in group])
        fe = np.where(np.isfinite(fe) & (fe > 0), fe, np.nan)
        sig = fe if np.all(np.isfinite(fe)) else None
        try:
            df = fit_force_vs_diameter(d, fb, sig)
        except AnalysisError:
            continue
        g = df.goodness
        lin = {True: "linear (quadratic term not significant)", False: "NOT linear "
               "(quadratic term significant)", None: "linearity not tested (< 4 diameters)"}
        note = f"R^2 = {df.r2:.4f}; {lin[df.linear]}"
        rows.append(_row("F_b = a + b D", "bead", vib, vel, "slope b", df.slope,
                         df.slope_stderr, "N/m", df.n, g.reduced_chi2, g.p_value, note))
        rows.append(_row("F_b = a + b D", "bead", vib, vel, "intercept a", df.intercept,
                         df.intercept_stderr, "N", df.n, g.reduced_chi2, g.p_value, note))
        mu = np.array([p.mu_eff for p in group])
        me = np.array([p.mu_stderr for p in group])
        try:
            pl = fit_power_law(d, mu, me if np.all(np.isfinite(me) & (me > 0)) else None)
        except AnalysisError:
            continue
        g = pl.goodness
        rows.append(_row("mu_eff = A D^p", "bead", vib, vel, "exponent p", pl.exponent,
                         pl.exponent_stderr, "", pl.n, g.reduced_chi2, g.p_value,
                         "p = -1 is mu_eff ~ 1/D (F_b linear in D through the origin)"))
    return rows


# ---- CSV --------------------------------------------------------------------------------
UNIT_COLUMNS = ("run_id", "unit_id", "attempt", "label", "intruder", "bead_diameter_m",
                "vibration", "drive_fraction", "velocity_m_s", "repeat", "travel_m",
                "window_start_m", "window_end_m", "steady", "force_n", "force_stderr",
                "force_n_eff", "lid_height_m", "phi", "pressure_pa", "mu_eff", "mu_stderr",
                "accel_rms_m_s2", "note", "window_rule")


def _fmt(v: object) -> object:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_fmt(v) for v in r])
    return path


def unit_rows(campaign: Campaign) -> tuple[list[str], list[list[object]]]:
    """One row per unit: every pull, then every gap (``note`` says what is missing)."""
    header = [*UNIT_COLUMNS]
    rows: list[list[object]] = []
    for r in sorted(campaign.pulls, key=lambda r: (r.run_id, r.unit_id)):
        d = asdict(r)
        rows.append([d[c] for c in UNIT_COLUMNS])
    for g in campaign.gaps:
        row: list[object] = [""] * len(UNIT_COLUMNS)
        row[0], row[1], row[3] = g.run_id, g.unit_id, g.label
        row[UNIT_COLUMNS.index("note")] = f"GAP: {g.what}"
        rows.append(row)
    return header, rows


def write_tables(out: Path, campaign: Campaign, pts: Sequence[Point],
                 fit_rows: Sequence[FitRow]) -> list[Path]:
    """units.csv, points.csv, fits.csv in ``out``; frequency-response.csv when the runs
    hold frequency responses (figure 2's data). The people's units (`rig.report.columns`):
    velocities in mm/s, lengths in mm, accelerations in g, the unit in every name."""
    header, rows = unit_rows(campaign)
    pnames = [f.name for f in fields(Point)]
    fnames = [f.name for f in fields(FitRow)]
    extra = []
    if campaign.responses:
        extra.append(write_csv(
            out / "frequency-response.csv",
            ["run_id", "unit_id", "frequency_hz", "accel_rms_g"],
            ([r.run_id, r.unit_id, float(f), float(a) / STANDARD_GRAVITY]
             for r in campaign.responses
             for f, a in zip(r.frequency_hz, r.rms_m_s2, strict=True))))
    return [*extra,
        write_csv(out / "units.csv", *columns.table(header, rows)),
        write_csv(out / "points.csv", *columns.table(
            pnames, ([getattr(p, n) for n in pnames] for p in pts))),
        write_csv(out / "fits.csv", *columns.fit_table(
            fnames, ([getattr(f, n) for n in fnames] for f in fit_rows))),
    ]
