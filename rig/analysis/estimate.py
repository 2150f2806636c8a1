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

from dataclasses import dataclass, replace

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


#: A slip: a one-sample drop beyond this many robust sd of the sample-to-sample steps.
SLIP_STEP_SIGMAS = 8.0
#: Whole teeth needed to measure how much cutting one at random moves the mean.
MIN_TEETH = 6


def slips(x: np.ndarray) -> np.ndarray:
    """Indices i where a stick-slip tooth ends (the force drops from sample i to i + 1 by
    more than SLIP_STEP_SIGMAS robust sd, 1.4826 MAD, of all steps; a drop spread over
    neighbouring steps is one slip, at its last step)."""
    d = np.diff(np.asarray(x, dtype=float))
    if d.size == 0:
        return np.zeros(0, dtype=np.int64)
    sd = 1.4826 * float(np.median(np.abs(d - np.median(d))))
    if not sd > 0:
        return np.zeros(0, dtype=np.int64)
    drops = np.flatnonzero(d < -SLIP_STEP_SIGMAS * sd)
    return drops[np.append(np.diff(drops) > 1, True)] if drops.size else drops


def stick_slip_estimate(x: np.ndarray) -> Estimate | None:
    """The mean of a stick-slip record with its error, None when it shows fewer than
    MIN_TEETH whole teeth (then `blocking_stderr` applies).

    A stick-slip force loads along each tooth and drops at the slip. The mean of a window
    is moved by the two teeth its ends cut, by an amount set by where they cut; blocking
    takes every block's ends for such cuts and states 4 to 5 times the error of the
    simulator's pulls without vibration. Here the error has two parts: the cuts, the
    variance of a tooth's partial sum (over its first c samples, about the tooth's mean)
    over where a cut falls, in which tooth (weighted by length: a cut falls in a long
    tooth more often) and where in it, twice (two ends) over N^2, of the teeth's loading
    ramps (lines of one slope, mean 0 in each tooth); and what is left once the ramps are
    taken off (each tooth's level, sensor noise, vibrated fluctuations), by
    `blocking_stderr`."""
    y = np.asarray(x, dtype=float)
    ends = slips(y)
    if ends.size < MIN_TEETH + 1:
        return None
    teeth = [y[lo:hi] for lo, hi in zip(ends[:-1] + 1, ends[1:] + 1, strict=True)]
    if min(t.size for t in teeth) < 3:
        return None  # slips every other sample: not a sawtooth this can resolve
    # one loading rate for every tooth (a line through each, mean 0, a common slope): a
    # slope per tooth would also take up the fluctuations slower than a tooth
    centred = [np.arange(t.size, dtype=float) - (t.size - 1) / 2.0 for t in teeth]
    slope = (sum(float(np.dot(c, t)) for c, t in zip(centred, teeth, strict=True))
             / sum(float(np.dot(c, c)) for c in centred))
    cut_means, cut_squares, weights, residuals = [], [], [], []
    for c, tooth in zip(centred, teeth, strict=True):
        ramp = slope * c
        partial = np.concatenate([[0.0], np.cumsum(ramp)])
        cut_means.append(float(partial.mean()))
        cut_squares.append(float(np.mean(partial**2)))
        weights.append(float(tooth.size))
        residuals.append(tooth - ramp)  # the tooth's level and fluctuations stay
    n = float(y.size)
    # over where a cut falls: which tooth (by length) and where in it
    cut_var = (float(np.average(cut_squares, weights=weights))
               - float(np.average(cut_means, weights=weights)) ** 2)
    cut = 2.0 * cut_var / n**2
    within = np.concatenate(residuals)
    try:
        noise = blocking_stderr(within)[0] ** 2 * within.size**2 / n**2
    except AnalysisError:
        noise = float(np.var(within, ddof=1)) / n
    var = cut + noise
    total = float(np.var(y, ddof=1))
    n_eff = min(total / var, n) if var > 0 else n
    return Estimate(value=float(y.mean()), stderr=float(np.sqrt(var)), n_eff=n_eff,
                    method=f"stick-slip: {ends.size - 1} whole teeth, the error of the two "
                    "cut at the ends and of what is left once their loading ramps are off",
                    corr=n / n_eff)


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
        teeth = stick_slip_estimate(y)
        if teeth is not None:
            return replace(teeth, corr=teeth.corr * scale)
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
