"""The uncertainty of a mean of correlated samples.

A force record sampled much faster than its correlation time holds far fewer independent
values than samples, so sigma / sqrt(N) under-states the error of its mean. Two estimators
of the variance of the mean are offered; both return an `Estimate` whose `n_eff` says how
many independent samples the record was worth.

- ``"blocking"`` (Flyvbjerg & Petersen 1989): average neighbours pairwise, level after
  level; the naive variance of the mean of the block means grows with the block size and
  levels off once blocks are longer than the correlation time. The level is chosen by a
  portmanteau test on the lag-1 autocorrelation of the block means (smallest level from
  which on the block means look uncorrelated, chi-square at 99 %, as Jonsson 2018), and
  the residual lag-1 correlation r of the chosen level is folded back in with the AR(1)
  factor (1 + r) / (1 - r): blocks just past the test still share a little correlation.
- ``"iact"``: the integrated autocorrelation time tau = 1 + 2 sum rho(t), summed up to the
  first lag M with M >= c tau (Sokal's automatic window, c = 6); var(mean) = var tau / N.

Both are invariant to adding a constant and scale with the data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from rig.errors import RigError


class AnalysisError(RigError):
    """The data cannot give the quantity asked for (too few samples, no overlap, ...)."""


@dataclass(frozen=True)
class Estimate:
    """A value with its 1-sigma standard error.

    ``n_eff`` is the number of independent samples the estimate is worth (N / tau for a
    mean of correlated samples, the repeat count for a mean over repeats); ``method`` says
    how ``stderr`` was obtained; ``corr`` is the correlation time (s) or length (m) of the
    samples when known, else the correlation in samples.
    """

    value: float
    stderr: float
    n_eff: float
    method: str
    corr: float = float("nan")

    def __sub__(self, other: Estimate) -> Estimate:
        return combine_difference(self, other)


def combine_difference(a: Estimate, b: Estimate) -> Estimate:
    """a - b for independent a and b: errors add in quadrature."""
    return Estimate(
        value=a.value - b.value,
        stderr=float(np.hypot(a.stderr, b.stderr)),
        n_eff=min(a.n_eff, b.n_eff),
        method=f"difference ({a.method}) - ({b.method})",
    )


def apply_tare(mean: Estimate, tare: Estimate) -> Estimate:
    """The tared mean force: mean - tare, the tare's error added in quadrature.

    For a mean taken on untared samples. When the samples were tared first with
    `subtract_tare`, use `tare_offset_error` instead (the tare is then a common offset the
    blocking error of the samples cannot see).
    """
    return combine_difference(mean, tare)


def subtract_tare(force_n: np.ndarray, tare: Estimate | float) -> np.ndarray:
    """Samples minus the tare value. The tare's error is not in the samples: add it to
    their mean with `tare_offset_error`."""
    value = tare.value if isinstance(tare, Estimate) else float(tare)
    return np.asarray(force_n, dtype=float) - value


def tare_offset_error(mean_of_tared: Estimate, tare: Estimate) -> Estimate:
    """Add the tare's error to a mean taken on samples already tared by `subtract_tare`."""
    return Estimate(
        value=mean_of_tared.value,
        stderr=float(np.hypot(mean_of_tared.stderr, tare.stderr)),
        n_eff=mean_of_tared.n_eff,
        method=f"{mean_of_tared.method} + tare error",
        corr=mean_of_tared.corr,
    )


@dataclass(frozen=True)
class BlockingLevel:
    """One level of the blocking transformation."""

    block_size: int     # samples per block
    n_blocks: int
    var_of_mean: float  # naive variance of the mean of the block means
    var_error: float    # its 1-sigma error, var * sqrt(2 / (n - 1))
    lag1: float         # lag-1 autocorrelation of the block means


def blocking_levels(x: np.ndarray, *, min_blocks: int = 4) -> list[BlockingLevel]:
    """All blocking levels of ``x`` down to ``min_blocks`` blocks."""
    y = np.asarray(x, dtype=float)
    # Centre first: makes the result exactly invariant to adding a constant.
    y = y - y.mean()
    levels: list[BlockingLevel] = []
    size = 1
    while y.size >= max(min_blocks, 2):
        n = y.size
        d = y - y.mean()
        c0 = float(np.dot(d, d) / n)
        c1 = float(np.dot(d[:-1], d[1:]) / n) if n > 1 else 0.0
        var = c0 / (n - 1)
        levels.append(
            BlockingLevel(
                block_size=size,
                n_blocks=n,
                var_of_mean=var,
                var_error=var * np.sqrt(2.0 / (n - 1)),
                lag1=c1 / c0 if c0 > 0 else 0.0,
            )
        )
        m = n // 2
        y = 0.5 * (y[0 : 2 * m : 2] + y[1 : 2 * m : 2])
        size *= 2
    return levels


def _choose_level(levels: list[BlockingLevel], *, min_blocks: int) -> int:
    """Smallest level from which on the block means look uncorrelated (portmanteau test:
    sum of n_k r1_k^2 over the remaining levels against chi-square at 99 %)."""
    usable = [k for k, lv in enumerate(levels) if lv.n_blocks >= min_blocks]
    if not usable:
        return len(levels) - 1
    last = usable[-1]
    stat = np.array([lv.n_blocks * lv.lag1**2 for lv in levels[: last + 1]])
    tail = np.cumsum(stat[::-1])[::-1]  # tail[k] = sum over levels k..last
    for k in range(last + 1):
        if tail[k] < stats.chi2.ppf(0.99, df=last + 1 - k):
            return k
    return last


def blocking_stderr(
    x: np.ndarray, *, min_blocks: int = 16
) -> tuple[float, float, BlockingLevel]:
    """(stderr, n_eff, chosen level) of the mean of ``x`` by blocking."""
    y = np.asarray(x, dtype=float)
    if y.size < 2 * min_blocks:
        raise AnalysisError(
            f"{y.size} samples are too few for a blocking error (need {2 * min_blocks})"
        )
    levels = blocking_levels(y, min_blocks=2)
    k = _choose_level(levels, min_blocks=min_blocks)
    lv = levels[k]
    r = float(np.clip(lv.lag1, 0.0, 0.5)) if k > 0 else 0.0
    var = lv.var_of_mean * (1.0 + r) / (1.0 - r)
    total = float(np.var(y, ddof=1))
    # var(mean) = var / n_eff
    n_eff = total / var if var > 0 else float(y.size)
    return float(np.sqrt(var)), min(n_eff, float(y.size)), lv


def autocorrelation(x: np.ndarray) -> np.ndarray:
    """Normalised autocorrelation rho(t), t = 0 .. N-1, by FFT (biased estimator)."""
    y = np.asarray(x, dtype=float)
    d = y - y.mean()
    n = d.size
    nfft = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(d, nfft)
    acov = np.fft.irfft(f * np.conj(f), nfft)[:n] / n
    if acov[0] <= 0:
        out = np.zeros(n)
        out[0] = 1.0
        return out
    return acov / acov[0]


def integrated_autocorrelation_time(x: np.ndarray, *, c: float = 6.0) -> float:
    """tau_int in samples with Sokal's automatic window (first M >= c tau(M))."""
    rho = autocorrelation(x)
    tau = 1.0 + 2.0 * np.cumsum(rho[1:])
    m = np.arange(1, rho.size)
    ok = m >= c * tau
    if not ok.any():
        raise AnalysisError(
            "the record is shorter than a few correlation times: no window satisfies "
            f"M >= {c} tau; take a longer steady window"
        )
    return float(max(tau[np.argmax(ok)], 1.0 / c))


def iact_stderr(x: np.ndarray, *, c: float = 6.0) -> tuple[float, float, float]:
    """(stderr, n_eff, tau in samples) of the mean of ``x`` from its autocorrelation time."""
    y = np.asarray(x, dtype=float)
    if y.size < 32:
        raise AnalysisError(f"{y.size} samples are too few for an autocorrelation time")
    tau = integrated_autocorrelation_time(y, c=c)
    var = float(np.var(y, ddof=1))
    return float(np.sqrt(var * tau / y.size)), y.size / tau, tau


def mean_estimate(
    x: np.ndarray, *, method: str = "blocking", spacing: float | None = None
) -> Estimate:
    """The mean of correlated samples ``x`` with its standard error.

    ``spacing`` (the sample interval in s, or the travel per sample in m) only converts the
    reported correlation scale ``corr`` from samples to physical units.
    """
    y = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(y)):
        raise AnalysisError("the samples hold NaN or infinity")
    scale = 1.0 if spacing is None else float(spacing)
    if method == "blocking":
        err, n_eff, lv = blocking_stderr(y)
        return Estimate(
            value=float(y.mean()),
            stderr=err,
            n_eff=n_eff,
            method=f"blocking (Flyvbjerg-Petersen), blocks of {lv.block_size} samples, "
            f"{lv.n_blocks} blocks, lag-1 r={lv.lag1:.3f}",
            corr=y.size / n_eff * scale,
        )
    if method == "iact":
        err, n_eff, tau = iact_stderr(y)
        return Estimate(
            value=float(y.mean()),
            stderr=err,
            n_eff=n_eff,
            method=f"integrated autocorrelation time tau={tau:.1f} samples (Sokal window)",
            corr=tau * scale,
        )
    if method == "naive":
        # Kept only to show in tests how badly it under-covers for correlated samples.
        return Estimate(
            value=float(y.mean()),
            stderr=float(np.std(y, ddof=1) / np.sqrt(y.size)),
            n_eff=float(y.size),
            method="naive sigma/sqrt(N) (wrong for correlated samples)",
            corr=scale,
        )
    raise AnalysisError(f"unknown error method {method!r}: use 'blocking' or 'iact'")
