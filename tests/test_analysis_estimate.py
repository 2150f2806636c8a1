"""The error of a mean of correlated samples: coverage over seeded simulations, and the
estimator's invariances."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import lfilter

from rig.analysis.estimate import (
    AnalysisError,
    Estimate,
    apply_tare,
    blocking_stderr,
    mean_estimate,
    subtract_tare,
    tare_offset_error,
)

N_SIM = 400
# 1-sigma coverage of 400 trials: 0.683 +- 0.023 (binomial sd); allow ~3.5 sd.
LOW, HIGH = 0.60, 0.76


def ar1(rng: np.random.Generator, n: int, phi: float, sigma: float) -> np.ndarray:
    """Stationary AR(1) noise of standard deviation sigma (burn-in dropped)."""
    e = rng.normal(0.0, sigma * np.sqrt(1.0 - phi**2), n + 500)
    return lfilter([1.0], [1.0, -phi], e)[500:]


def coverage(method: str, phi: float, n: int = 4000) -> float:
    hits = 0
    for seed in range(N_SIM):
        rng = np.random.default_rng(seed)
        truth = rng.uniform(-1.0, 1.0)
        x = truth + ar1(rng, n, phi, 0.3)
        est = mean_estimate(x, method=method)
        hits += abs(est.value - truth) <= est.stderr
    return hits / N_SIM


@pytest.mark.parametrize("phi", [0.9, 0.97])
def test_blocking_error_covers_truth_at_nominal_rate(phi: float) -> None:
    rate = coverage("blocking", phi)
    print(f"blocking coverage phi={phi}: {rate:.3f}")
    assert LOW <= rate <= HIGH


def test_iact_error_covers_truth_at_nominal_rate() -> None:
    rate = coverage("iact", 0.9)
    print(f"iact coverage phi=0.9: {rate:.3f}")
    assert LOW <= rate <= HIGH


def test_naive_error_undercovers_correlated_noise() -> None:
    # sigma/sqrt(N) ignores the ~19 samples of correlation of AR(1) at phi = 0.9
    rate = coverage("naive", 0.9)
    print(f"naive coverage phi=0.9: {rate:.3f}")
    assert rate < 0.35


def test_white_noise_blocking_matches_naive_and_n_eff() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(size=8192)
    blk = mean_estimate(x, method="blocking")
    naive = mean_estimate(x, method="naive")
    assert blk.stderr == pytest.approx(naive.stderr, rel=0.25)
    assert blk.n_eff == pytest.approx(x.size, rel=0.4)


def test_correlated_noise_has_fewer_effective_samples() -> None:
    rng = np.random.default_rng(3)
    phi = 0.95
    x = ar1(rng, 20000, phi, 1.0)
    est = mean_estimate(x, method="blocking", spacing=1e-3)
    tau = (1 + phi) / (1 - phi)  # integrated autocorrelation time of AR(1), samples
    assert est.n_eff == pytest.approx(x.size / tau, rel=0.35)
    assert est.corr == pytest.approx(tau * 1e-3, rel=0.35)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    shift=st.floats(-1e4, 1e4, allow_nan=False),
    scale=st.floats(1e-3, 1e3),
)
def test_blocking_error_invariant_to_offset_and_scales_with_data(
    seed: int, shift: float, scale: float
) -> None:
    rng = np.random.default_rng(seed)
    x = ar1(rng, 1024, 0.8, 1.0)
    base, _, _ = blocking_stderr(x)
    shifted, _, _ = blocking_stderr(x + shift)
    scaled, _, _ = blocking_stderr(scale * x)
    assert shifted == pytest.approx(base, rel=1e-6)
    assert scaled == pytest.approx(scale * base, rel=1e-6)


def test_too_few_samples_and_nan_are_refused() -> None:
    with pytest.raises(AnalysisError):
        mean_estimate(np.ones(10))
    with pytest.raises(AnalysisError):
        mean_estimate(np.array([1.0, np.nan] * 100))
    with pytest.raises(AnalysisError):
        mean_estimate(np.ones(100), method="sigma/sqrt(N)")


def test_tare_subtracted_with_its_error() -> None:
    mean = Estimate(0.05, 3e-4, 100.0, "blocking")
    tare = Estimate(0.01, 4e-4, 50.0, "blocking")
    tared = apply_tare(mean, tare)
    assert tared.value == pytest.approx(0.04)
    assert tared.stderr == pytest.approx(5e-4)
    rng = np.random.default_rng(0)
    f = 0.05 + ar1(rng, 4096, 0.9, 1e-3)
    on_tared = mean_estimate(subtract_tare(f, tare))
    raw = mean_estimate(f)
    assert on_tared.value == pytest.approx(raw.value - tare.value)
    with_tare = tare_offset_error(on_tared, tare)
    assert with_tare.stderr == pytest.approx(np.hypot(raw.stderr, tare.stderr), rel=1e-6)
