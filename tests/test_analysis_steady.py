"""Steady-state window and mean of synthetic pulls: known steady mean, known overshoot
(exponential relaxation), AR(1) noise and optional stick-slip sawtooth."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from rig.analysis.estimate import AnalysisError, Estimate
from rig.analysis.steady import analyse_pull, steady_mean, steady_window

N_SIM = 400
LOW, HIGH = 0.60, 0.76  # binomial tolerance around 0.683 for 400 trials


def ar1(rng: np.random.Generator, n: int, phi: float, sigma: float) -> np.ndarray:
    e = rng.normal(0.0, sigma * np.sqrt(1.0 - phi**2), n + 500)
    return lfilter([1.0], [1.0, -phi], e)[500:]


def sawtooth(rng: np.random.Generator, s: np.ndarray, period: float, amp: float) -> np.ndarray:
    """Stick-slip: linear loading then a sudden slip, periods jittered +-40 %, zero mean
    over every tooth (so the steady mean is unchanged)."""
    out = np.zeros_like(s)
    start = 0.0
    while start < s[-1]:
        p = period * rng.uniform(0.6, 1.4)
        m = (s >= start) & (s < start + p)
        out[m] = amp * ((s[m] - start) / p - 0.5)
        start += p
    return out


def synthetic_pull(
    rng: np.random.Generator,
    *,
    f_ss: float,
    overshoot: float,
    scale: float,
    travel: float = 0.05,
    n: int = 6000,
    phi: float = 0.95,
    sigma: float = 1e-3,
    stick_period: float = 0.0,
    downward: bool = True,
) -> tuple[np.ndarray, np.ndarray, float]:
    """(x, force, travel of the peak): a loading ramp to f_ss + overshoot at 0.3 scale,
    then relaxation f_ss + overshoot exp(-(s - s_peak) / scale)."""
    s = np.linspace(0.0, travel, n)
    s_peak = 0.3 * scale
    f = np.where(
        s < s_peak,
        (f_ss + overshoot) * s / s_peak,
        f_ss + overshoot * np.exp(-(s - s_peak) / scale),
    )
    f = f + ar1(rng, n, phi, sigma)
    if stick_period:
        f = f + sawtooth(rng, s, stick_period, 3 * sigma)
    x = 0.1 - s if downward else 0.02 + s
    return x, f, s_peak


def leftover_bias(window_start_travel: float, end: float, s_peak: float, a: float,
                  scale: float) -> float:
    """Mean of the overshoot a exp(-(s - s_peak)/scale) over the window (exact integral)."""
    u0 = (window_start_travel - s_peak) / scale
    u1 = (end - s_peak) / scale
    return a * scale * (np.exp(-u0) - np.exp(-u1)) / (end - window_start_travel)


@pytest.mark.parametrize("stick", [0.0, 1.5e-3])
@pytest.mark.parametrize("downward", [True, False])
def test_window_starts_after_the_overshoot_and_mean_is_recovered(
    stick: float, downward: bool
) -> None:
    for seed in range(20):
        rng = np.random.default_rng(seed)
        f_ss = rng.uniform(0.01, 0.05)
        a = rng.uniform(0.2, 1.0) * f_ss
        scale = rng.uniform(1e-3, 4e-3)
        x, f, s_peak = synthetic_pull(rng, f_ss=f_ss, overshoot=a, scale=scale,
                                      stick_period=stick, downward=downward)
        res = analyse_pull(x, f, overshoot_scale_m=scale, dt=1e-2)
        w = res.window
        s0 = abs(w.start_m - x[0])
        assert w.steady, w.rule
        assert s0 > s_peak + 2 * scale
        assert w.end_index == x.size and abs(w.end_m - x[-1]) == 0
        # what is left of the overshoot in the window is small against the stated error
        assert leftover_bias(s0, abs(x[-1] - x[0]), s_peak, a, scale) < 0.5 * res.force.stderr
        assert abs(res.force.value - f_ss) < 3.5 * res.force.stderr
        assert "peak at" in w.rule and w.numbers["p_trend"] > 0.01


@pytest.mark.parametrize("stick", [0.0, 1.5e-3])
def test_window_and_error_cover_the_steady_mean_at_nominal_rate(stick: float) -> None:
    hits = 0
    flagged = 0
    for seed in range(N_SIM):
        rng = np.random.default_rng(1000 + seed)
        f_ss = rng.uniform(0.01, 0.05)
        x, f, _ = synthetic_pull(rng, f_ss=f_ss, overshoot=0.5 * f_ss, scale=3e-3,
                                 stick_period=stick)
        res = analyse_pull(x, f, overshoot_scale_m=3e-3)
        hits += abs(res.force.value - f_ss) <= res.force.stderr
        flagged += not res.window.steady
    rate = hits / N_SIM
    print(f"pull coverage (stick-slip period {stick} m): {rate:.3f}, not steady {flagged}")
    assert LOW <= rate <= HIGH
    assert flagged / N_SIM < 0.06


def test_bead_overshoot_of_one_grain_diameter() -> None:
    rng = np.random.default_rng(5)
    d = 1.2e-3
    x, f, s_peak = synthetic_pull(rng, f_ss=0.2, overshoot=0.15, scale=d, travel=0.02,
                                  n=4000, sigma=5e-3)
    w = steady_window(x, f, overshoot_scale_m=d)
    assert w.steady
    assert abs(w.start_m - x[0]) > s_peak + 2 * d
    assert abs(w.peak_m - x[0]) == pytest.approx(s_peak, abs=d / 2)


def test_drift_to_the_end_is_not_steady() -> None:
    rng = np.random.default_rng(11)
    s = np.linspace(0, 0.05, 6000)
    f = 0.02 + 0.2 * s + ar1(rng, s.size, 0.9, 2e-4)  # hardening all along
    w = steady_window(0.1 - s, f, overshoot_scale_m=3e-3)
    assert not w.steady
    assert "NOT steady" in w.rule


def test_too_short_record_is_flagged_not_steady() -> None:
    rng = np.random.default_rng(2)
    x, f, _ = synthetic_pull(rng, f_ss=0.02, overshoot=0.01, scale=3e-3, travel=0.012,
                             n=2000)
    w = steady_window(x, f, overshoot_scale_m=3e-3)
    assert not w.steady
    assert "too short" in w.rule
    assert 0 <= w.start_index < w.end_index == x.size


def test_bad_input_is_refused() -> None:
    with pytest.raises(AnalysisError):
        steady_window(np.arange(100.0), np.ones(99), overshoot_scale_m=1.0)
    with pytest.raises(AnalysisError):
        steady_window(np.arange(100.0), np.ones(100), overshoot_scale_m=0.0)
    back_and_forth = np.concatenate([np.linspace(0, 1, 100), np.linspace(1, 0, 100)])
    with pytest.raises(AnalysisError):
        steady_window(back_and_forth, np.ones(200), overshoot_scale_m=0.1)


def test_steady_mean_units_of_correlation_scale() -> None:
    rng = np.random.default_rng(4)
    f = 1.0 + ar1(rng, 8192, 0.9, 0.1)
    by_time = steady_mean(f, dt=0.01)
    x = np.linspace(0, 8191e-6, 8192)
    by_travel = steady_mean(f, x=x)
    assert isinstance(by_time, Estimate)
    assert by_time.stderr == by_travel.stderr
    assert by_time.corr / 0.01 == pytest.approx(by_travel.corr / 1e-6)
    assert by_time.n_eff < f.size / 5


@settings(max_examples=25, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    offset=st.floats(-10.0, 10.0),
    gain=st.floats(1e-2, 1e2),
)
def test_window_invariant_to_force_offset_gain_and_direction(
    seed: int, offset: float, gain: float
) -> None:
    rng = np.random.default_rng(seed)
    x, f, _ = synthetic_pull(rng, f_ss=0.02, overshoot=0.01, scale=3e-3, n=3000)
    ref = steady_window(x, f, overshoot_scale_m=3e-3)
    moved = steady_window(x, offset + gain * f, overshoot_scale_m=3e-3)
    upward = steady_window(2 * x[0] - x, f, overshoot_scale_m=3e-3)  # same pull, travelling up
    for other in (moved, upward):
        assert (other.start_index, other.end_index, other.steady) == (
            ref.start_index, ref.end_index, ref.steady)


def test_samples_after_the_stage_stopped_are_left_out() -> None:
    rng = np.random.default_rng(8)
    x, f, _ = synthetic_pull(rng, f_ss=0.02, overshoot=0.01, scale=3e-3)
    rest = 800
    x_all = np.concatenate([x, np.full(rest, x[-1])])
    f_all = np.concatenate([f, 0.02 * np.exp(-np.arange(rest) / 100.0)])  # spring relaxes
    w = steady_window(x_all, f_all, overshoot_scale_m=3e-3)
    assert w.end_index == x.size
    assert w.numbers["samples_at_rest_dropped"] == rest
    assert w.steady
