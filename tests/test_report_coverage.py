"""Every stated error of the report is a claim: over many synthetic campaigns (pulls
drawn from a known curve with the simulator's 5 % run-to-run scatter, through the
report's own `points` and `fits`), the 1-sigma interval of each fitted quantity covers
the truth 68.3 % of the time, within 3 binomial sigmas, and a fit the design cannot
support is refused with its reason rather than stated with a small error.

(The same claim on the simulated rig with changed physics is measured by
`rig sim ensemble`; see README "Coverage of the stated errors".)"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from rig.report import fitting, tables
from rig.report.runs import Campaign, PullRecord

SCATTER = 0.05  # the simulator's run-to-run scatter of a pull's steady force
P68 = 0.6827
S_T_P = 6e-5 * 352.0  # S_t P(h): mu_eff = F / S_t P


def pull(i: int, *, v: float, value: float, vib: str = "100 %", level: float = 1.0,
         intruder: str = "wire", diameter: float = 0.0) -> PullRecord:
    """One synthetic pull: ``value`` is the wire's mu_eff, or a bead pull's force (N)."""
    force = value * S_T_P if intruder == "wire" else value
    return PullRecord(
        run_id="r", unit_id=f"u{i}", attempt=1, index=i, label="",
        intruder=intruder, bead_diameter_m=diameter, vibration=vib,
        vibration_kind="fraction", vibration_value=level, drive_fraction=level,
        velocity_m_s=v, repeat=1, travel_m=8e-3, window_start_m=3e-3, window_end_m=8e-3,
        steady=True, window_rule="", force_n=force, force_stderr=0.005 * force,
        force_n_eff=50.0, lid_height_m=0.08, phi=math.nan, pressure_pa=352.0,
        mu_eff=force / S_T_P if intruder == "wire" else math.nan,
        mu_stderr=0.005 * force / S_T_P, accel_rms_m_s2=3.4 * level)


def campaign(rng: np.random.Generator, design) -> Campaign:
    """``design``: (kwargs of `pull` without value, true value, repeats) per point."""
    c = Campaign()
    for kw, true, repeats in design:
        for _ in range(repeats):
            c.pulls.append(pull(len(c.pulls), value=true * (1 + SCATTER
                                                            * rng.standard_normal()), **kw))
    return c


def coverage(rng, design, select, truth: float, n: int) -> tuple[float, float, int]:
    """(coverage, found fraction, found count) of the row ``select`` picks."""
    t = []
    for _ in range(n):
        rows = [r for r in fitting.fits(tables.points(campaign(rng, design))) if select(r)]
        assert len(rows) == 1, rows
        t.append((rows[0].value - truth) / rows[0].stderr)
    t = np.array(t)
    found = np.isfinite(t)
    return float(np.mean(np.abs(t[found]) < 1.0)), float(found.mean()), int(found.sum())


def assert_honest(cov: float, n: int) -> None:
    assert abs(cov - P68) < 3 * math.sqrt(P68 * (1 - P68) / n), cov


VSTAR = 8.5e-4


def test_one_repeat_per_velocity_still_gives_an_honest_vstar():
    """The weights were the pulls' blocking errors (0.5 %), which leave out the run
    scatter: one repeat per point gave "no linear regime" on a truly linear curve."""
    rng = np.random.default_rng(11)
    design = [({"v": v}, v / VSTAR, 1) for v in (1e-6, 2e-6, 5e-6, 1e-5, 2e-5)]
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "V*", VSTAR, 800)
    assert found > 0.99
    assert_honest(cov, n)


@pytest.mark.parametrize(("repeats", "n"), [(2, 1000), (3, 600)])
def test_vstar_error_covers_the_truth_at_68_percent(repeats: int, n: int) -> None:
    """A simulated campaign takes ~10 s, too slow for the hundreds coverage needs: these
    are synthetic pulls with the simulator's 5 % run scatter (its force chain adds < 1 %
    per pull). The error as a plain pooled stderr covered 62 % with 2 repeats."""
    rng = np.random.default_rng(repeats)
    design = [({"v": v}, v / VSTAR, repeats) for v in (2e-6, 5e-6, 1e-5)]
    cov, found, count = coverage(rng, design, lambda r: r.parameter == "V*", VSTAR, n)
    assert found > 0.99  # a truly linear curve is (almost) never refused
    assert_honest(cov, count)


def test_vstar_from_two_velocities_is_refused_not_stated_small():
    rng = np.random.default_rng(3)
    design = [({"v": v}, v / VSTAR, 5) for v in (3.3e-4, 1e-3)]
    rows = fitting.fits(tables.points(campaign(rng, design)))
    (row,) = [r for r in rows if r.parameter == "V*"]
    assert math.isnan(row.value) and math.isnan(row.stderr)
    assert "not fitted" in row.note and "3 or more" in row.note


def test_beta_error_is_widened_by_the_residuals_and_t():
    """mu = mu0 + beta ln V, 2 repeats at 5 velocities (pool of 5 dof): a pooled error
    taken as exact covered about 62 %."""
    rng = np.random.default_rng(5)
    beta, mu0, v0 = 0.06, 3.0, 1e-4
    vs = (1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3)
    design = [({"v": v, "vib": "0 %", "level": 0.0}, mu0 + beta * math.log(v / v0), 2)
              for v in vs]
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "beta"
                             and r.fit.endswith("all velocities"), beta, 1500)
    assert found == 1.0
    assert_honest(cov, n)


def _bead_design(slope: float, wire_force: float, v: float = 3.3e-5):
    design = [({"v": v}, wire_force / S_T_P, 5)]  # the wire's value is its mu_eff
    for d in (2e-3, 3e-3, 4e-3, 6e-3):
        design.append(({"v": v, "intruder": "bead", "diameter": d},
                       wire_force + slope * d, 3))
    return design


def test_bead_slope_and_exponent_errors_are_honest():
    """F_b = F(wire + bead) - F(wire) = b D: the 3-repeat errors of each point used as
    exact weights gave errors 1.5-1.75 times too small (45-50 % coverage)."""
    rng = np.random.default_rng(7)
    design = _bead_design(slope=7.0, wire_force=0.02)
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "slope b", 7.0, 800)
    assert found == 1.0
    assert_honest(cov, n)
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "exponent p", -1.0, 800)
    assert found == 1.0
    assert_honest(cov, n)
    # the intercept carries the wire partner's error, common to every F_b of the group
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "intercept a", 0.0, 800)
    assert found == 1.0
    assert_honest(cov, n)


def test_two_bead_sizes_give_no_slope_with_a_small_error():
    rng = np.random.default_rng(2)
    design = _bead_design(slope=7.0, wire_force=0.02)[:3]
    (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design)))
              if r.parameter == "slope b"]
    assert math.isnan(row.stderr) and "not fitted" in row.note


GAMMA_MAX = 3.0  # the simulated rig's: the threshold 1 - gamma vanishes at 1 / 3


def _mu_spring_block(v: float, level: float) -> float:
    """A wire curve with the spring-block model's low-V form: the threshold
    mu0 (1 - gamma) approached like sqrt(V) below gamma = 1, linear above."""
    gamma = GAMMA_MAX * level
    if gamma < 1:
        return 3.0 * (1 - gamma) + 20.0 * math.sqrt(v)
    return v / VSTAR * gamma


def test_the_vanishing_level_is_extrapolated_to_v0_with_an_honest_error():
    """Read at the lowest velocity, the level came out 0.6027 +- 0.0001 for a true 0.513:
    the finite-V threshold sits far above 1 - gamma (it goes like sqrt(V)). And the
    levels beyond it, whose sqrt(V) 'threshold' is ~0 with a tiny absolute error, must
    not pin the line: with them in it the scatter was 1.7 times the stated error."""
    rng = np.random.default_rng(13)
    levels = (0.0, 0.08, 0.16, 0.24, 0.5, 1.0)  # as tests/protocols/coverage-vanishing
    design = [({"v": v, "vib": f"{lv:.0%}", "level": lv}, _mu_spring_block(v, lv), 2)
              for lv in levels for v in (2e-6, 5e-6, 1e-5)]
    truth = 1 / GAMMA_MAX
    values, errors = [], []
    for _ in range(400):
        (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design)))
                  if r.fit.startswith("threshold vanishing")]
        values.append(row.value)
        errors.append(row.stderr)
    v, e = np.array(values), np.array(errors)
    assert np.all(np.isfinite(v))
    assert 0.8 < float(np.std(v, ddof=1) / np.mean(e)) < 1.25
    assert abs(float(np.mean(v)) - truth) < 3 * float(np.std(v)) / math.sqrt(v.size) + 2e-3
    assert_honest(float(np.mean(np.abs(v - truth) <= e)), v.size)


def test_relative_weights_on_the_fit_not_on_the_noisy_means(monkeypatch):
    """With the relative scatter put on each point's measured mean, a point that
    fluctuated low got a smaller error and more weight: at 10 % scatter and 2 repeats V*
    came out 0.73 % high, 7.6 standard errors over 1500 campaigns. On the fit's own
    values (one reweighting pass) it is unbiased."""
    monkeypatch.setattr(sys.modules[__name__], "SCATTER", 0.10)
    rng = np.random.default_rng(5)
    design = [({"v": v}, v / VSTAR, 2) for v in (1e-5, 3.3e-5, 1e-4, 3.3e-4)]
    values = np.array([r.value for _ in range(1500)
                       for r in fitting.fits(tables.points(campaign(rng, design)))
                       if r.parameter == "V*" and math.isfinite(r.value)])
    assert values.size > 1450
    assert abs(values.mean() - VSTAR) < 3 * values.std() / math.sqrt(values.size)


@pytest.mark.parametrize("bend", [0.0, 1e5])
def test_vstar_limit_error_is_honest_on_a_bending_curve(bend):
    """mu = V / V* + b V^2 over the coverage bench's wire design (10 um/s .. 1 mm/s, 3
    repeats): V* (V -> 0) covers the true V*, straight or bending (on the simulator's
    curve, which is not a quadratic, 59 to 74 %: README)."""
    rng = np.random.default_rng(21)
    design = [({"v": v}, v / VSTAR + bend * v * v, 3)
              for v in (1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3)]
    cov, found, n = coverage(rng, design, lambda r: r.parameter == "V* (V -> 0)", VSTAR,
                             700)
    assert found > 0.99
    assert_honest(cov, n)


def test_vstar_limit_keeps_its_range_on_a_log_bending_curve():
    """mu = V / V* (1 + 0.05 ln(1 + V / 30 um/s)), the simulator's kind of bend (not a
    quadratic), over the coverage bench's wire design: the linear test keeps the top
    velocity of its range in some campaigns and not in others, and V* (V -> 0) over the
    linear regime's range measured a slope over one range or the other by the noise of
    that point (coverage of its noise-free fit 58 %, mean z +0.40, before the linear
    regime was bounded at mu_eff 1/2). Over the quadratic's own range it covers."""
    vs = (1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3)
    curve = [(v, v / VSTAR * (1 + 0.05 * math.log1p(v / 3e-5))) for v in vs]
    noise_free = Campaign(pulls=[pull(2 * i + j, v=v, value=m)
                                 for i, (v, m) in enumerate(curve) for j in range(2)])
    (target,) = [r for r in fitting.fits(tables.points(noise_free))
                 if r.parameter == "V* (V -> 0)"]
    rng = np.random.default_rng(21)
    design = [({"v": v}, m, 3) for v, m in curve]
    linear_ranges = set()
    z, same_range = [], []
    for _ in range(600):
        rows = fitting.fits(tables.points(campaign(rng, design)))
        linear_ranges |= {r.n for r in rows if r.parameter == "V*"}
        for row in (r for r in rows if r.parameter == "V* (V -> 0)" and r.value == r.value):
            z.append((row.value - target.value) / row.stderr)
            same_range.append(row.n == target.n)
    assert len(linear_ranges - {0}) >= 2  # the case: the linear regime's range moves
    assert len(z) > 0.98 * 600
    assert np.mean(same_range) > 0.95
    assert_honest(float(np.mean(np.abs(np.array(z)) < 1.0)), len(z))


@pytest.mark.parametrize("repeats", [1, 3])
def test_beta_est_is_refused_inside_the_linear_regime(repeats):
    rng = np.random.default_rng(1)
    design = [({"v": v}, v / VSTAR, repeats) for v in (1e-5, 3.3e-5, 1e-4, 5e-4)]
    (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design)))
              if r.parameter == "beta_est"]
    assert math.isnan(row.value) and "not fitted" in row.note


def test_every_fitted_quantity_has_its_definition():
    rng = np.random.default_rng(4)
    design = [*_bead_design(7.0, 0.02),
              *[({"v": v}, v / VSTAR, 3) for v in (1e-6, 2e-6, 5e-6, 1e-5, 3.3e-5)]]
    rows = fitting.fits(tables.points(campaign(rng, design)))
    assert rows and all(r.definition for r in rows), [r.parameter for r in rows
                                                      if not r.definition]


def test_a_vanishing_level_the_design_cannot_give_is_named_or_refused():
    """A level left with one velocity has no V -> 0 threshold: with the same lowest
    velocity everywhere the report gives the finite-V level, named so; otherwise it
    refuses with the reason (the row was silently missing)."""
    rng = np.random.default_rng(2)

    def design(kept: float):
        return [({"v": v, "vib": f"{lv:.0%}", "level": lv}, _mu_spring_block(v, lv), 2)
                for lv in (0.0, 0.08, 0.16, 0.24, 0.5) for v in (2e-6, 5e-6, 1e-5)
                if not (lv == 0.16 and v != kept)]

    (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design(2e-6))))
              if r.fit.startswith("threshold vanishing")]
    assert row.fit.endswith("at a finite V") and row.parameter == "drive fraction at V"
    (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design(5e-6))))
              if r.fit.startswith("threshold vanishing")]
    assert math.isnan(row.value) and "16%" in row.note and "not fitted" in row.note


def _simulator_bend(vs: tuple[float, ...]) -> list[float]:
    """The simulated rig's own mu_eff(V) / (V / V*) at full drive (the spring-block curve,
    `simulators.packing`), normalised to its lowest velocity: 1.00 at 1 um/s, 1.05 at
    330 um/s, 1.09 at 1 mm/s."""
    from simulators.packing import DragModel, PackingParams, accel_rms

    params = PackingParams()
    drag = DragModel(params)
    rms = float(accel_rms(params, params.drive_frequency_ref, params.drive_voltage_max))
    ratio = [drag.steady(v, rms).total / v for v in vs]
    return [r / ratio[0] for r in ratio]


def test_vstar_range_does_not_move_with_the_noise_of_a_point_near_vstar():
    """paper-wire's design at full drive (7 velocities 1 um/s .. 1 mm/s, 5 repeats) on the
    simulator's curve: 1 mm/s (mu_eff 1.3, 9 % above the V -> 0 slope) sat at the linear
    test's edge, kept in 35 and cut in 24 of 60 simulated campaigns, and V* jumped 1.1 %
    with it: its error covered the noise-free fit in 58 %. Here, without the bound: 40 %
    of the campaigns on the noise-free fit's range, coverage 56.5 %. The linear regime is
    now sought only where mu_eff <= 1/2 (`LINEAR_MU_MAX`): 92 % on that range (the test
    still cuts 330 um/s, 5 % above the V -> 0 slope, in 8 %, and covers 37 % there),
    coverage 65 %."""
    vs = (1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3)
    curve = [(v, v / VSTAR * g) for v, g in zip(vs, _simulator_bend(vs), strict=True)]
    noise_free = Campaign(pulls=[pull(2 * i + j, v=v, value=m)
                                 for i, (v, m) in enumerate(curve) for j in range(2)])
    (target,) = [r for r in fitting.fits(tables.points(noise_free)) if r.parameter == "V*"]
    rng = np.random.default_rng(8)
    design = [({"v": v}, m, 5) for v, m in curve]
    z, same_range = [], []
    for _ in range(600):
        (row,) = [r for r in fitting.fits(tables.points(campaign(rng, design)))
                  if r.parameter == "V*"]
        if row.value == row.value:
            z.append((row.value - target.value) / row.stderr)
            same_range.append(row.n == target.n)
    assert len(z) > 0.99 * 600
    assert np.mean(same_range) > 0.85, np.mean(same_range)
    assert_honest(float(np.mean(np.abs(np.array(z)) < 1.0)), len(z))
