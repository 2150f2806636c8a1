"""Fits recover the parameters synthetic campaigns were generated with (seeded random true
values, pulls at the paper's velocities, 5 repeats), within their stated uncertainty at the
nominal rate."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.analysis.aggregate import Repeat, aggregate, pooled_stderr
from rig.analysis.estimate import AnalysisError, Estimate
from rig.analysis.fits import (
    beta_est,
    beta_est_from_curve,
    fit_force_vs_diameter,
    fit_linear,
    fit_log,
    fit_power_law,
    threshold_vanishing,
)

# The paper's velocity range, with the two of beta_est among them.
VELOCITIES = np.array([1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4, 3.3e-4, 5e-4, 1e-3, 3.3e-3])
N_SIM = 400
LOW, HIGH = 0.60, 0.76  # binomial tolerance around 0.683 for 400 trials


def campaign(rng, law, noise, *, repeats=5, relative=False):
    """Points aggregated over repeats of a curve mu = law(V) with Gaussian noise."""
    rows = []
    for v in VELOCITIES:
        for _ in range(repeats):
            mu = law(v)
            e = noise * (mu if relative else 1.0)
            rows.append(Repeat("wire", 1.0, float(v), float(mu + e * rng.normal())))
    pts = aggregate(rows)
    v = np.array([p.velocity_m_s for p in pts])
    m = np.array([p.mean for p in pts])
    e = np.array([p.stderr for p in pts])
    return pts, v, m, e


def test_linear_regime_recovers_v_star_at_nominal_rate() -> None:
    hits = hits_raw = 0
    chi2 = []
    for seed in range(N_SIM):
        rng = np.random.default_rng(seed)
        v_star = 10 ** rng.uniform(math.log10(2e-4), math.log10(3e-3))
        pts, v, m, e = campaign(rng, lambda vv, vs=v_star: vv / vs, 0.1, relative=True)
        linear = v <= 1e-4  # the points flagged linear
        pooled = pooled_stderr([p for p, f in zip(pts, linear, strict=True) if f])
        fit = fit_linear(v[linear], m[linear], pooled)
        hits += abs(fit.v_star_m_s - v_star) <= fit.v_star_stderr
        chi2.append(fit.goodness.reduced_chi2)
        raw = fit_linear(v, m, e, mask=linear)
        hits_raw += abs(raw.v_star_m_s - v_star) <= raw.v_star_stderr
    rate, rate_raw = hits / N_SIM, hits_raw / N_SIM
    print(f"V* coverage: pooled errors {rate:.3f}, per-point 5-repeat errors {rate_raw:.3f}")
    assert LOW <= rate <= HIGH
    # weights from 5-repeat rms are too noisy: the stated error is too small
    assert rate_raw < LOW
    assert np.mean(chi2) == pytest.approx(1.0, abs=0.2)


def test_log_regime_and_beta_est_recover_beta_at_nominal_rate() -> None:
    hits = {"beta": 0, "mu0": 0, "beta_est": 0}
    for seed in range(N_SIM):
        rng = np.random.default_rng(10_000 + seed)
        beta, mu0 = rng.uniform(0.01, 0.1), rng.uniform(0.5, 3.0)
        v0 = 1e-4  # fixed reference velocity of the fit
        pts, v, m, _ = campaign(rng, lambda vv, b=beta, a=mu0: a + b * np.log(vv / 1e-4), 0.02)
        err = pooled_stderr(pts, model="absolute")
        fit = fit_log(v, m, err, v0_m_s=v0)
        hits["beta"] += abs(fit.beta - beta) <= fit.beta_stderr
        hits["mu0"] += abs(fit.mu0 - mu0) <= fit.mu0_stderr
        two = beta_est_from_curve(v, m, err)
        hits["beta_est"] += abs(two.value - beta) <= two.stderr
    rates = {k: h / N_SIM for k, h in hits.items()}
    print(f"log-regime coverage: {rates}")
    for rate in rates.values():
        assert LOW <= rate <= HIGH


@settings(max_examples=30, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), v0=st.floats(1e-7, 1e-1))
def test_log_fit_does_not_depend_on_the_choice_of_v0(seed: int, v0: float) -> None:
    rng = np.random.default_rng(seed)
    m = 1.0 + 0.05 * np.log(VELOCITIES / 1e-4) + 0.01 * rng.normal(size=VELOCITIES.size)
    err = np.full(VELOCITIES.size, 0.01)
    a = fit_log(VELOCITIES, m, err)
    b = fit_log(VELOCITIES, m, err, v0_m_s=v0)
    assert b.beta == pytest.approx(a.beta, rel=1e-6)
    assert b.beta_stderr == pytest.approx(a.beta_stderr, rel=1e-6)
    assert b.predict(VELOCITIES) == pytest.approx(a.predict(VELOCITIES), rel=1e-6, abs=1e-9)
    assert b.cov[0][1] == b.cov[1][0]
    assert abs(a.cov[0][1]) < 1e-3 * a.cov[0][0]  # V0 = geometric mean: uncorrelated


def test_beta_est_formula_and_errors() -> None:
    lo, hi = Estimate(1.0, 0.03, 5, "t"), Estimate(1.2, 0.04, 5, "t")
    b = beta_est(lo, hi)
    span = math.log(5e-4 / 3.3e-5)
    assert b.value == pytest.approx(0.2 / span)
    assert b.stderr == pytest.approx(0.05 / span)
    with pytest.raises(AnalysisError):
        beta_est(lo, hi, v_low_m_s=1e-3, v_high_m_s=1e-4)
    with pytest.raises(AnalysisError):
        beta_est_from_curve([1e-5, 1e-4], [1.0, 1.1], [0.1, 0.1])


def test_bead_force_linear_in_diameter() -> None:
    d = np.array([2e-3, 3e-3, 4e-3, 5e-3, 6e-3])
    linear_hits = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        slope, icpt = rng.uniform(10, 50), rng.uniform(-0.01, 0.01)
        err = np.full(d.size, 0.005)
        f = icpt + slope * d + err * rng.normal(size=d.size)
        fit = fit_force_vs_diameter(d, f, err)
        assert abs(fit.slope - slope) < 3.5 * fit.slope_stderr
        assert fit.r2 > 0.95
        assert len(fit.residuals) == d.size
        linear_hits += bool(fit.linear)
    assert linear_hits >= 16  # the quadratic test at 5 % rejects a line rarely
    # a strong curvature is detected
    rng = np.random.default_rng(99)
    err = np.full(d.size, 0.002)
    f = 20 * d + 8e3 * d**2 + err * rng.normal(size=d.size)
    fit = fit_force_vs_diameter(d, f, err)
    assert fit.linear is False and fit.quad_p < 0.05 and fit.quad_coef > 0
    # with three diameters the curvature cannot be tested
    assert fit_force_vs_diameter(d[:3], f[:3], err[:3]).linear is None


def test_mu_eff_falling_like_one_over_d() -> None:
    rng = np.random.default_rng(3)
    d = np.array([2e-3, 3e-3, 4e-3, 6e-3])
    mu = 12e-3 / d * (1 + 0.03 * rng.normal(size=d.size))
    fit = fit_power_law(d, mu, 0.03 * mu)
    assert abs(fit.exponent + 1) < 3 * fit.exponent_stderr
    assert fit.exponent_stderr < 0.2


def test_threshold_vanishing_level_recovered_at_nominal_rate() -> None:
    levels = np.linspace(0.0, 1.0, 9)
    hits = 0
    for seed in range(N_SIM):
        rng = np.random.default_rng(seed)
        level0, mu_th0 = rng.uniform(0.4, 0.8), rng.uniform(0.5, 2.0)
        floor = rng.uniform(0.0, 0.05)  # viscous mu at the lowest velocity, present all along
        mu = np.maximum(mu_th0 * (1 - levels / level0), 0.0) + floor
        err = np.full(levels.size, 0.02)
        mu = mu + err * rng.normal(size=levels.size)
        fit = threshold_vanishing(levels, mu, err)
        assert fit.found and not fit.extrapolated
        assert abs(fit.level - level0) < 4.5 * fit.level_stderr
        assert all(levels[i] < level0 + 0.126 for i in fit.used)
        hits += abs(fit.level - level0) <= fit.level_stderr
    rate = hits / N_SIM
    print(f"vanishing-level coverage: {rate:.3f}")
    assert LOW <= rate <= HIGH


def test_threshold_that_does_not_fall_is_not_found() -> None:
    levels = np.linspace(0.0, 1.0, 5)
    fit = threshold_vanishing(levels, 1.0 + levels, np.full(5, 0.01), floor=0.0)
    assert not fit.found and math.isnan(fit.level)


def test_fit_refuses_too_few_points() -> None:
    with pytest.raises(AnalysisError):
        fit_linear([1e-5], [0.1])
    with pytest.raises(AnalysisError):
        fit_log([1e-5, 1e-5], [0.1, 0.2], [0.1, 0.1])
