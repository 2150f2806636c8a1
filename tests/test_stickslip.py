"""The spring-block solver against closed forms, the paper's limits and its own claims."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from simulators.stickslip import (
    ModelInputError,
    Regime,
    kernel,
    mean_force,
    mean_force_grid,
    threshold_estimate,
    trajectory,
)
from simulators.stickslip.constants import FIGURE4A_GAMMAS, FIGURE4A_OMEGA, FIGURE4A_VELOCITIES

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def sliding_limit(v: float, gamma: float, omega: float) -> float:
    return 2.0 / math.pi * math.asin(min(1.0, v / (omega * gamma / abs(omega**2 - 1.0))))


# --- closed forms of the pieces --------------------------------------------------------

@SETTINGS
@given(
    s=st.sampled_from([-1.0, 1.0]),
    x0=st.floats(-3, 3), v0=st.floats(-3, 3), th0=st.floats(0, 2 * math.pi),
    gamma=st.floats(0, 10),
    w=st.sampled_from([0.05, 0.8, 1.0 - 1e-9, 1.0, 1.0 + 1e-7, 2.0, 10.0, 60.0]),
    tau=st.floats(0, 8),
)
def test_slip_closed_form_matches_the_ode(s, x0, v0, th0, gamma, w, tau):
    """The sinc form holds at, near and away from resonance (no 0/0 at w = 1)."""
    sol = solve_ivp(lambda t, y: [y[1], s - y[0] - gamma * math.sin(th0 + w * t)],
                    (0.0, tau), [x0, v0], method="DOP853", rtol=1e-12, atol=1e-12)
    x, v = kernel.slip_state(s, x0, v0, th0, gamma, w, tau)
    scale = 1.0 + abs(x0) + abs(v0) + gamma * (1.0 + tau)
    assert abs(x - sol.y[0, -1]) < 1e-9 * scale
    assert abs(v - sol.y[1, -1]) < 1e-9 * scale


@SETTINGS
@given(
    th=st.floats(0, 2 * math.pi, exclude_max=True),
    frac=st.floats(-0.999, 0.999),
    gamma=st.floats(0.0, 3.0),
    w=st.sampled_from([0.3, 1.0, 2.0, 10.0]),
    V=st.floats(1e-3, 2.0),
)
def test_stick_ends_at_the_first_outward_crossing(th, frac, gamma, w, V):
    """Dense sampling finds no earlier |F| = 1 than the bracketed root."""
    f0 = frac  # start strictly inside the friction cone
    xb = f0 - gamma * math.sin(th)
    k, sigma, sign = kernel.stick_end(xb, th, V, gamma, w)
    tau = k * 2 * math.pi / w + sigma
    f_end = xb + V * tau + gamma * math.sin(th + w * tau)
    assert sign in (-1, 1)
    assert abs(f_end - sign) < 1e-9
    ts = np.linspace(0.0, tau, 20001)[:-1]
    f = xb + V * ts + gamma * np.sin(th + w * ts)
    assert np.all(np.abs(f) < 1.0 + 1e-9)
    assert np.all(np.abs(f[: max(1, len(f) - 3)]) < 1.0)


def test_long_stick_skips_periods_in_closed_form():
    """V = 1e-12: the stick lasts ~1e11 drive periods and ends on a crest of the drive."""
    k, sigma, sign = kernel.stick_end(0.0, 0.0, 1e-12, 0.3, 10.0)
    assert sign == 1 and k > 10**10
    th_end = (10.0 * sigma) % (2 * math.pi)
    assert abs(th_end - math.pi / 2) < 1e-3  # the first crest to reach 1 - gamma


@pytest.mark.parametrize("V,gamma,omega", [(0.01, 0.28, 10.0), (0.1, 1.4, 10.0),
                                           (0.05, 7.0, 10.0), (0.05, 0.5, 1.0),
                                           (0.02, 1.2, 2.0), (0.01, 0.5, 0.05)])
def test_no_slip_end_is_missed(V, gamma, omega):
    """Inside every slip piece the relative velocity keeps its sign (dense sampling),
    and inside every stick the force stays in the cone."""
    bufs = kernel.new_buffers(400, 4000)
    _, _, npieces = kernel.simulate(V, gamma, omega, 0, 0.0, V, 0.0, 400, 1e9, 10**7, 1e4,
                                    *bufs)
    pieces = bufs[-2][:npieces]
    assert npieces > 50
    for mode, x0, v0, th0, tau, k, _ in pieces:
        if mode == 0:
            if k == 0:
                ts = np.linspace(0, tau, 400)[1:-1]
                f = x0 + V * ts + gamma * np.sin(th0 + omega * ts)
                assert np.all(np.abs(f) <= 1.0 + 1e-12)
            continue
        ts = np.linspace(0, tau, 800)[1:-1]
        vs = np.array([kernel.slip_state(mode, x0, v0, th0, gamma, omega, t)[1] for t in ts])
        assert np.all(-mode * (vs - V) > -1e-12), "a slip ran past the end of the slip"


# --- the paper's analytic results ------------------------------------------------------

@pytest.mark.parametrize("gamma", [50.0, 200.0, 1000.0])
@pytest.mark.parametrize("ratio", [0.01, 0.2, 0.6])
def test_always_sliding_limit_holds_at_large_gamma(gamma, ratio):
    """<F> -> (2/pi) arcsin(V/A); the relative deviation falls like 1/gamma^2
    (measured: 2.6e-2 at gamma 7, 4.9e-4 at 50, 1.2e-6 at 1000)."""
    omega = 10.0
    amp = omega * gamma / (omega**2 - 1.0)
    r = mean_force(ratio * amp, gamma, omega, rtol=1e-9)
    exact = sliding_limit(ratio * amp, gamma, omega)
    assert r.regime is Regime.SLIPPING
    assert abs(r.value / exact - 1.0) < 40.0 / gamma**2


def test_small_velocity_linear_regime():
    """mu_eff = mu (sqrt 2 / pi) V / V_s: linear in V at strong vibration."""
    gamma, omega = 1000.0, 10.0
    vs = omega * gamma / (omega**2 - 1) / math.sqrt(2.0)  # rms spring velocity
    for v in (1e-3, 1e-2, 1e-1):
        r = mean_force(v, gamma, omega)
        assert r.value == pytest.approx(math.sqrt(2.0) / math.pi * v / vs, rel=1e-4)


@pytest.mark.parametrize("omega", [1.0, 2.0, 10.0])
@pytest.mark.parametrize("gamma", [0.1, 0.28, 0.5, 0.9])
def test_threshold_is_one_minus_gamma_below_one(gamma, omega):
    t = threshold_estimate(gamma, omega)
    assert abs(t.value - (1.0 - gamma)) <= 3 * t.error + 1e-12
    assert t.error < 1e-6
    assert t.exponent == pytest.approx(0.5, abs=0.01)  # <F> - F_th ~ sqrt(V)


@pytest.mark.parametrize("omega", [2.0, 10.0, 0.5])
@pytest.mark.parametrize("gamma", [1.1, 1.5, 3.0])
def test_threshold_vanishes_above_one(gamma, omega):
    t = threshold_estimate(gamma, omega)
    assert abs(t.value) <= 3 * t.error + 1e-10


def test_resonance_unbounded_exactly_above_den_hartog_bound():
    """At w = 1 Coulomb friction bounds the motion only while gamma < 4/pi."""
    for gamma in (0.5, 1.0, 1.25, 1.26):
        r = mean_force(0.05, gamma, 1.0)
        assert r.regime is not Regime.UNBOUNDED and math.isfinite(r.value)
    for gamma in (1.28, 1.5, 3.0):
        r = mean_force(0.05, gamma, 1.0)
        assert r.regime is Regime.UNBOUNDED
        assert math.isnan(r.value)
        assert math.isnan(threshold_estimate(gamma, 1.0).value)


# --- corner cases: never a hang, a NaN or a silent wrong number -------------------------

def test_pure_sliding_is_exactly_one():
    for gamma, v in ((0.28, 2.0), (7.0, 3.0), (0.0, 0.5), (2.0, 10.0)):
        r = mean_force(v, gamma, 10.0)
        assert r.value == 1.0 and r.regime is Regime.SLIDING


def test_no_vibration_grazes_every_natural_period_and_slides():
    """gamma = 0: the slip touches V tangentially each 2 pi and must keep slipping."""
    for v in (1e-4, 0.01, 0.3):
        r = mean_force(v, 0.0, 10.0)
        assert r.value == 1.0 and r.regime is Regime.SLIDING and r.converged


def test_zero_velocity_is_stuck_or_symmetric():
    assert mean_force(0.0, 0.5, 10.0).regime is Regime.STUCK
    assert mean_force(0.0, 0.5, 10.0).value == 0.0
    assert abs(mean_force(0.0, 3.0, 10.0).value) < 1e-9


def test_odd_in_velocity():
    a, b = mean_force(0.05, 0.7, 10.0), mean_force(-0.05, 0.7, 10.0)
    assert b.value == -a.value and b.regime is a.regime


@pytest.mark.parametrize("V,gamma,omega", [
    (1e-8, 0.28, 10.0), (1e-8, 3.0, 10.0), (10.0, 0.5, 10.0), (0.05, 1 - 1e-9, 10.0),
    (0.05, 1 + 1e-9, 10.0), (1e-4, 1 - 1e-9, 2.0), (1e-4, 1 + 1e-9, 2.0),
    (0.05, 0.5, 1.0), (0.05, 2.0, 1.0), (0.01, 0.5, 1e-2), (0.01, 2.0, 1e-2),
    (0.01, 0.5, 1e2), (0.01, 20.0, 1e2), (0.3, 0.0, 1.0), (1e-3, 0.5, 1.0 + 1e-6),
])
def test_stress_set_finishes_with_a_number_or_a_named_regime(V, gamma, omega):
    r = mean_force(V, gamma, omega)
    if r.regime is Regime.UNBOUNDED:
        assert omega == pytest.approx(1.0, abs=1e-3) and gamma > 4 / math.pi
        return
    assert math.isfinite(r.value) and -1.0 <= r.value <= 1.0
    assert r.converged, r
    assert r.error <= max(1e-6 * abs(r.value), 1e-12) * 1.0001


def test_gamma_approaches_one_from_both_sides_continuously():
    below = mean_force(0.01, 1 - 1e-9, 10.0).value
    at = mean_force(0.01, 1.0, 10.0).value
    above = mean_force(0.01, 1 + 1e-9, 10.0).value
    assert abs(below - at) < 1e-6 and abs(above - at) < 1e-6


def test_ten_million_drive_periods_keep_the_phase():
    """Integrating 1e7 periods (phase wrapped, whole periods removed) changes nothing."""
    short = mean_force(0.1, 7.0, 10.0, rtol=1e-10)
    long = mean_force(0.1, 7.0, 10.0, rtol=1e-10, min_periods=1e7)
    assert long.periods >= 1e7
    assert long.value == pytest.approx(short.value, abs=short.error + long.error + 1e-12)


def test_bad_input_names_the_parameter():
    with pytest.raises(ModelInputError, match="gamma"):
        mean_force(0.1, -1.0, 10.0)
    with pytest.raises(ModelInputError, match="omega"):
        mean_force(0.1, 1.0, 0.0)
    with pytest.raises(ModelInputError, match="velocity"):
        mean_force(float("nan"), 1.0, 10.0)
    with pytest.raises(ModelInputError, match="rtol"):
        mean_force(0.1, 1.0, 10.0, rtol=0.5)


# --- properties and self-consistency -----------------------------------------------------

@SETTINGS
@given(V=st.floats(1e-4, 5.0), gamma=st.floats(0.0, 10.0),
       omega=st.sampled_from([0.5, 2.0, 3.7, 10.0]))
def test_mean_force_bounded_and_sliding_is_one(V, gamma, omega):
    r = mean_force(V, gamma, omega)
    assert -1.0 <= r.value <= 1.0
    assert r.converged
    if V > 3.0 * (1.0 + omega * gamma / abs(omega**2 - 1.0)):
        assert r.value == 1.0


@SETTINGS
@given(V=st.floats(1e-3, 1.0), gi=st.integers(0, len(FIGURE4A_GAMMAS) - 1))
def test_continuous_in_velocity(V, gi):
    gamma = FIGURE4A_GAMMAS[gi]
    a = mean_force(V, gamma, FIGURE4A_OMEGA).value
    b = mean_force(V * (1 + 1e-5), gamma, FIGURE4A_OMEGA).value
    assert abs(b - a) < 1e-3


def test_error_estimates_cover_the_converged_value_on_the_figure_grid():
    coarse = mean_force_grid(FIGURE4A_VELOCITIES[::3], FIGURE4A_GAMMAS, FIGURE4A_OMEGA,
                             rtol=1e-5)
    fine = mean_force_grid(FIGURE4A_VELOCITIES[::3], FIGURE4A_GAMMAS, FIGURE4A_OMEGA,
                           rtol=1e-11)
    miss = np.abs(coarse.values - fine.values) > coarse.errors + fine.errors + 1e-13
    assert not miss.any(), np.argwhere(miss)
    assert np.all(coarse.errors <= 1e-5 * np.abs(coarse.values) + 1e-13)


def test_mean_force_equals_mean_spring_position():
    """For a bounded motion <x''> = 0, so <F> = <x> over a long window."""
    V, gamma, omega = 0.05, 0.7, 10.0
    tr = trajectory(V, gamma, omega, duration=2000.0, samples=400_001, skip=500.0)
    r = mean_force(V, gamma, omega)
    assert np.mean(tr.force) == pytest.approx(r.value, abs=2e-3)
    assert np.mean(tr.x) == pytest.approx(r.value, abs=2e-3)


def test_trajectory_obeys_the_model():
    tr = trajectory(0.05, 0.7, 10.0, duration=50.0, samples=50_001, skip=100.0)
    stick = tr.mode == 0
    assert stick.any() and (~stick).any()
    assert np.all(np.abs(tr.force) <= 1.0 + 1e-9)
    assert np.allclose(tr.v[stick], 0.05)
    assert np.all(tr.force[~stick] == tr.mode[~stick])
    # In a slip the friction opposes the relative velocity.
    slip = ~stick
    assert np.all(np.sign(0.05 - tr.v[slip]) * tr.mode[slip] >= -1e-9)


def test_package_docstring_example_runs():
    import doctest

    import simulators.stickslip as pkg

    assert doctest.testmod(pkg).failed == 0


@pytest.mark.parametrize("V,gamma,omega", [(3.0, 7.0, 10.0), (20.0, 3.0, 0.817)])
def test_chattering_zero_length_sticks_end_as_sliding(V, gamma, omega):
    """The slip velocity returns to V again and again with sticks of zero length (a
    grazing cascade): the solver must neither stall on them nor call them stick-slip."""
    r = mean_force(V, gamma, omega)
    assert r.value == 1.0 and r.regime is Regime.SLIDING
    assert r.method != "zeno" and r.periods < 3e5
