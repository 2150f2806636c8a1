"""Steady drag on the wire and the bead, through the real spring-block solver.

What a physicist would check against sections 3-5 of the paper: the linear regime and
its V*, the log hardening and its beta, drag reduction by vibration, geometrical
hardening of the bead (F_b ~ D) and its lasting log growth under vibration.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulators.packing import (
    DragModel,
    PackingModelError,
    PackingParams,
    approximate_mean_force,
)
from simulators.stickslip import mean_force

P = PackingParams()
A_MAX = P.accel_rms_max


@pytest.fixture(scope="module")
def drag() -> DragModel:
    return DragModel(P)  # shared, so its cache spares repeated solves


def _slope_through_origin(v, y):
    return float(np.sum(v * y) / np.sum(v * v))


def _log_slope(v, y):
    return float(np.polyfit(np.log(v), y, 1)[0])


# --- wire ---------------------------------------------------------------------------------
@pytest.mark.parametrize("v_star", [8.5e-4, 4e-4])
def test_linear_regime_at_max_drive_recovers_the_configured_v_star(v_star):
    d = DragModel(P.replace(linear_velocity=v_star))
    v = np.array([1e-6, 3e-6, 1e-5, 3e-5])
    mu = np.array([d.wire_mu_eff(x, A_MAX) for x in v])
    assert mu[0] / v[0] == pytest.approx(1 / v_star, rel=5e-3)  # the V -> 0 slope
    assert 1 / _slope_through_origin(v, mu) == pytest.approx(v_star, rel=0.02)
    # Linear, not a threshold: a decade in V is a decade in drag.
    assert mu[2] / mu[0] == pytest.approx(10.0, rel=0.03)


def test_linear_regime_holds_over_the_papers_low_velocity_range(drag):
    v = np.array([1e-5, 5e-5, 1e-4, 2e-4, 4e-4])
    mu = np.array([drag.wire_mu_eff(x, A_MAX) for x in v])
    fitted = 1 / _slope_through_origin(v, mu)
    # The log hardening of mu(V) tilts a fit over this range by a few percent only.
    assert fitted == pytest.approx(P.linear_velocity, rel=0.06)
    assert np.all(mu < 0.5)


@pytest.mark.parametrize("beta", [0.06, 0.15])
def test_log_hardening_without_vibration_recovers_beta(beta):
    d = DragModel(P.replace(wire_beta=beta))
    v = np.geomspace(1e-3, 5e-3, 5)  # V >> V0: mu0 + beta ln(V / V0)
    mu = np.array([d.wire_mu_eff(x, 0.0) for x in v])
    assert _log_slope(v, mu) == pytest.approx(beta, rel=0.05)
    # Over two decades a log law fits to better than 1 % (inside 5-run error bars),
    # against a rise ten times larger.
    wide = np.geomspace(5e-5, 5e-3, 9)
    mu_w = np.array([d.wire_mu_eff(x, 0.0) for x in wide])
    resid = mu_w - np.polyval(np.polyfit(np.log(wide), mu_w, 1), np.log(wide))
    assert np.max(np.abs(resid / mu_w)) < 0.01
    assert mu_w[-1] - mu_w[0] > 10 * np.max(np.abs(resid))
    # ... and a dynamical threshold mu0 at low V.
    assert d.wire_mu_eff(1e-8, 0.0) == pytest.approx(P.wire_mu0, rel=1e-3)


def test_drag_falls_strongly_as_vibration_grows(drag):
    levels = [0.0, 0.25, 0.5, 0.75, 1.0]
    for v in (1e-5, 1e-4):
        mu = [drag.wire_mu_eff(v, lvl * A_MAX) for lvl in levels]
        assert np.all(np.diff(mu) < 0), mu
        assert mu[-1] < 0.05 * mu[0]


def test_threshold_survives_weak_vibration_and_vanishes_above_gamma_1(drag):
    weak = 0.25 * A_MAX  # gamma = 0.75: a plateau near mu0 (1 - gamma)
    expected = P.wire_mu0 * (1 - P.gamma_max * 0.25)
    low = drag.wire_mu_eff(1e-7, weak)
    assert low == pytest.approx(expected, rel=0.1)
    assert drag.wire_mu_eff(1e-6, weak) < 1.25 * low  # a decade in V: +13 %, not 10x
    # Above gamma = 1 no plateau: the drag keeps falling with V.
    strong = 0.5 * A_MAX  # gamma = 1.5
    assert drag.wire_mu_eff(1e-6, strong) < 0.01
    assert drag.wire_mu_eff(1e-5, strong) > 5 * drag.wire_mu_eff(1e-6, strong)


def test_wire_force_is_mu_eff_times_pressure_times_surface(drag):
    s = drag.steady(1e-4, 0.0)
    assert s.pressure == pytest.approx(350.0, rel=0.02)
    assert s.wire == pytest.approx(s.wire_mu_eff * s.pressure * P.wire_surface, rel=1e-12)
    assert s.total == s.wire and s.bead == 0.0 and math.isnan(s.bead_mu_eff)
    deeper = drag.steady(1e-4, 0.0, depth=0.026)
    assert deeper.wire_mu_eff == s.wire_mu_eff and deeper.wire > s.wire


# --- bead ---------------------------------------------------------------------------------
def test_bead_effective_friction_is_6_at_2mm_and_2_at_6mm_without_vibration(drag):
    assert drag.bead_mu_eff(1e-4, 0.0, 2e-3) == pytest.approx(6.0, rel=0.03)
    assert drag.bead_mu_eff(1e-4, 0.0, 6e-3) == pytest.approx(2.0, rel=0.03)


def _bead_force_per_d(drag, v, rms, diameters):
    return np.array([drag.steady(v, rms, bead_diameter=x).bead / x for x in diameters])


def test_bead_force_grows_linearly_with_diameter(drag):
    diameters = [2e-3, 3e-3, 4e-3, 6e-3]
    for v in (1e-5, 1e-3):
        per_d = _bead_force_per_d(drag, v, 0.0, diameters)
        np.testing.assert_allclose(per_d, per_d[0], rtol=1e-12)
    per_d = _bead_force_per_d(drag, 1e-5, A_MAX, diameters)  # max vibration, slow
    np.testing.assert_allclose(per_d, per_d[0], rtol=0.03)


def test_bead_departs_from_linearity_at_high_vibration_and_velocity(drag):
    def ratio(v, rms):
        small, big = _bead_force_per_d(drag, v, rms, [2e-3, 6e-3])
        return big / small

    assert abs(ratio(1e-5, A_MAX) - 1) < 0.03
    assert abs(ratio(5e-3, A_MAX) - 1) > 0.08
    assert ratio(5e-3, 0.0) == pytest.approx(1.0, rel=1e-12)


def test_bead_has_no_linear_regime_but_slow_log_growth_at_max_vibration(drag):
    v = np.array([1e-6, 1e-5, 1e-4, 1e-3])
    mu = np.array([drag.bead_mu_eff(x, A_MAX, 2e-3) for x in v])
    assert np.all(np.diff(mu) > 0)
    assert mu[0] > 0.5 * mu[2]  # linear would be 1 %
    steps = np.diff(mu)  # per decade: roughly even, i.e. logarithmic
    assert steps.max() < 2.0 * steps.min()
    # Vibration still lowers the bead's drag.
    assert mu[2] < 0.8 * drag.bead_mu_eff(1e-4, 0.0, 2e-3)


def test_bead_log_slope_changes_little_with_vibration_energy(drag):
    def beta_est(rms):
        lo, hi = 3.3e-5, 5e-4  # the paper's two velocities
        return (drag.bead_mu_eff(hi, rms, 2e-3) - drag.bead_mu_eff(lo, rms, 2e-3)) / math.log(
            hi / lo)

    weak, strong = beta_est(math.sqrt(0.2) * A_MAX), beta_est(A_MAX)  # energy x 5
    assert 0 < weak and 0 < strong
    assert strong / weak == pytest.approx(1.0, abs=0.25)
    assert beta_est(0.0) == pytest.approx(
        P.bead_beta * P.bead_hardening_length / 2e-3, rel=0.02)


def test_total_force_is_wire_plus_bead(drag):
    s = drag.steady(1e-4, 0.5 * A_MAX, bead_diameter=4e-3)
    assert s.total == pytest.approx(s.wire + s.bead)
    assert s.bead == pytest.approx(s.bead_mu_eff * math.pi * 4e-3**2 * s.pressure)
    assert s.wire == pytest.approx(drag.steady(1e-4, 0.5 * A_MAX).wire)
    assert len(s.regimes) == 2


# --- solver interface ---------------------------------------------------------------------
def test_each_point_is_solved_once():
    calls = []

    def counting(*args, **kw):
        calls.append(args)
        return mean_force(*args, **kw)

    d = DragModel(P, counting)
    for _ in range(3):
        d.steady(1e-4, A_MAX, bead_diameter=2e-3)
        d.wire_mu_eff(1e-4, A_MAX)
    assert len(calls) == 3  # the V* calibration, the wire and the bead
    d.steady(1e-4, 0.0, bead_diameter=2e-3)  # no vibration: <F~> = 1, no solve
    assert len(calls) == 3


def test_drive_on_the_elastic_resonance_is_an_error(drag):
    with pytest.raises(PackingModelError, match=r"unbounded.*wire at V=0.0001 m/s.*f0=489\.7 Hz"):
        drag.wire_mu_eff(1e-4, A_MAX, frequency=P.natural_frequency)


def test_bad_inputs_are_rejected(drag):
    with pytest.raises(PackingModelError, match="pulling velocity"):
        drag.wire_mu_eff(-1e-4, 0.0)
    with pytest.raises(PackingModelError, match="bead diameter"):
        drag.bead_mu_eff(1e-4, 0.0, 0.0)
    with pytest.raises(PackingModelError, match="accelerometer rms"):
        drag.wire_mu_eff(1e-4, -1.0)
    with pytest.raises(PackingModelError, match="phi"):
        drag.steady(1e-4, 0.0, phi=0.9)


def test_stand_in_agrees_with_the_solver_in_its_limits():
    exact, approx = DragModel(P), DragModel(P, approximate_mean_force)
    assert approx.wire_mu_eff(1e-4, 0.0) == exact.wire_mu_eff(1e-4, 0.0)
    # V -> 0 at max drive: both give V / V* by construction of the calibration.
    assert approx.wire_mu_eff(1e-6, A_MAX) == pytest.approx(
        exact.wire_mu_eff(1e-6, A_MAX), rel=0.01)
