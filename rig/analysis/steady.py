"""The steady-state window of one pull and its mean drag force.

Rule (`steady_window`), in travel s = distance moved since the first sample, with
L = ``overshoot_scale_m`` (the e-folding length of the start-up overshoot: wire a few
mm, bead about one grain diameter; knowing only the travel after which the force looks
steady, pass a third of it). Samples after the stage has stopped (the position no longer
changes at the end of the record) are left out: the force relaxes there.
1. Peak: the force is averaged in bins of L/4 over the first ``peak_search_m`` of travel
   (3 L by default, at most half the record); the peak is the bin with the largest mean
   (bins average the noise and the stick-slip teeth).
2. Truncation by MSER (White's marginal standard error rule, on the L/4 bin means): among
   the starts from ``min_skip`` L past the peak up to the one that leaves ``min_length_m``
   (3 L by default), take the one that minimises var(bins after it) / (bins after it) --
   the squared standard error of the mean that would remain. It balances the bias of a
   leftover overshoot against the noise of a shorter window.
3. MSER alone tolerates a bias of about one standard error; the window therefore starts
   ``margin`` L later still (2 by default: the leftover of an exponential relaxation
   falls by e^-2 = 0.14), which brings the coverage of the error bar to nominal.
4. Steady flag: the window, cut into ``n_blocks`` blocks, must show no drift -- neither
   a linear trend of the block means against travel (t-test of the slope) nor a first
   block differing from the others (t-test), each at level ``alpha`` (1 %) -- and the
   MSER minimum must not sit at the last allowed start (a trend running to the end). The
   block means' own scatter is the noise scale, so correlated noise and stick-slip teeth
   shorter than a block are accounted for. If the record is too short for the rule, the window
   is everything past ``min_skip`` L after the peak and ``steady`` is False.
5. The overshoot's own relaxation length is fitted past the peak (`relaxation_length`);
   where it is clearly longer than L (by 2 standard errors, more than 1.5 L), steps 1-4
   run again at the fitted length, so the window waits for it, or the pull is too short.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize, stats

from rig.analysis.estimate import AnalysisError, Estimate, apply_tare, mean_estimate, slips


@dataclass(frozen=True)
class SteadyWindow:
    """The steady-state part of one pull.

    ``start_m``/``end_m`` are stage positions (same coordinate as ``x_m``); the samples are
    ``force[start_index:end_index]``. ``rule`` says in words how the window was chosen and
    ``numbers`` holds the figures behind it (peak, trend, p-values, starts tried).
    """

    start_m: float
    end_m: float
    start_index: int
    end_index: int
    steady: bool
    peak_m: float
    peak_index: int
    rule: str
    numbers: dict[str, float] = field(default_factory=dict)

    @property
    def length_m(self) -> float:
        return abs(self.end_m - self.start_m)

    def select(self, values: np.ndarray) -> np.ndarray:
        """The samples of ``values`` inside the window."""
        return np.asarray(values)[self.start_index : self.end_index]


def _travel(x_m: np.ndarray) -> np.ndarray:
    x = np.asarray(x_m, dtype=float)
    direction = 1.0 if x[-1] >= x[0] else -1.0
    return (x - x[0]) * direction


def _drift_pvalues(s: np.ndarray, f: np.ndarray, n_blocks: int) -> tuple[float, float, float]:
    """(p of the linear trend, p of first block vs the rest, trend over the window in N)."""
    edges = np.linspace(0, s.size, n_blocks + 1).astype(int)
    means = np.array([f[a:b].mean() for a, b in itertools.pairwise(edges)])
    centres = np.array([s[a:b].mean() for a, b in itertools.pairwise(edges)])
    fit = stats.linregress(centres, means)
    p_trend = float(fit.pvalue) if np.isfinite(fit.pvalue) else 1.0
    rest = means[1:]
    sd = float(np.std(rest, ddof=1))
    if sd > 0:
        t = (means[0] - rest.mean()) / (sd * np.sqrt(1.0 + 1.0 / rest.size))
        p_first = float(2.0 * stats.t.sf(abs(t), df=rest.size - 1))
    else:
        p_first = 1.0 if means[0] == rest.mean() else 0.0
    return p_trend, p_first, float(fit.slope * (centres[-1] - centres[0]))


def _bin_means(s: np.ndarray, f: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """(means, counts) of ``f`` in travel bins of ``width``; empty bins are NaN."""
    idx = (s / width).astype(int)
    nb = int(idx.max()) + 1
    counts = np.bincount(idx, minlength=nb)
    sums = np.bincount(idx, weights=f, minlength=nb)
    means = np.full(nb, np.nan)
    np.divide(sums, counts, out=means, where=counts > 0)
    return means, counts


def _mser(means: np.ndarray, first: int, last: int) -> tuple[int, np.ndarray]:
    """The truncation bin in [first, last] minimising var(rest) / len(rest)."""
    scores = np.full(last - first + 1, np.inf)
    for j, d in enumerate(range(first, last + 1)):
        rest = means[d:]
        rest = rest[np.isfinite(rest)]
        if rest.size >= 2:
            scores[j] = float(np.var(rest)) / rest.size
    return first + int(np.argmin(scores)), scores


#: An overshoot that relaxes over more than this many times the scale given is waited
#: for at its own length (`relaxation_length`).
SLOWER_RELAXATION = 1.5


def steady_window(
    x_m: np.ndarray,
    force_n: np.ndarray,
    *,
    overshoot_scale_m: float,
    min_skip: float = 1.0,
    margin: float = 2.0,
    n_blocks: int = 8,
    alpha: float = 0.01,
    min_length_m: float | None = None,
    peak_search_m: float | None = None,
) -> SteadyWindow:
    """Find the steady-state window of one pull after its start-up overshoot.

    ``x_m``: stage positions (either direction of travel), ``force_n``: tared force,
    ``overshoot_scale_m``: relaxation length of the overshoot. See the module docstring
    for the rule; the window always runs to the end of the record. Where the pull's own
    overshoot relaxes clearly slower than ``overshoot_scale_m`` (`relaxation_length`,
    more than SLOWER_RELAXATION times it), the rule is applied at the pull's own length,
    and a record too short for that is not steady: at the scale given the window kept
    +0.7 to 1.0 % of a 3 mm overshoot on a 12 mm pull, 4 to 5 times its error, and the
    drift test, whose blocks carry stick-slip teeth, did not see it.
    """
    options = dict(min_skip=min_skip, margin=margin, n_blocks=n_blocks, alpha=alpha,
                   min_length_m=min_length_m, peak_search_m=peak_search_m)
    window = _window_at_scale(x_m, force_n, overshoot_scale_m, **options)
    fitted = relaxation_length(x_m, force_n, window, overshoot_scale_m)
    # clearly slower: by 2 of its standard errors (the vibrated fluctuations alone fit
    # 1.5 to 5 mm for a 1 mm relaxation in a fifth of full-drive pulls)
    if fitted is None or not fitted[0] - 2.0 * fitted[1] > SLOWER_RELAXATION * overshoot_scale_m:
        return window
    own = fitted[0]
    slower = _window_at_scale(x_m, force_n, own, **options)
    numbers = {**slower.numbers, "relaxation_length_m": own,
               "overshoot_scale_given_m": float(overshoot_scale_m)}
    rule = (f"the overshoot relaxes over {own * 1e3:.2f} mm (fitted), not the "
            f"{overshoot_scale_m * 1e3:.2f} mm given: the rule at that length; " + slower.rule)
    return replace(slower, rule=rule, numbers=numbers)


def relaxation_length(x_m: np.ndarray, force_n: np.ndarray, window: SteadyWindow,
                      scale: float) -> tuple[float, float] | None:
    """The relaxation length of the pull's overshoot and its standard error, fitted to
    the force from one ``scale`` past the peak on (F + A exp(-(s - s_peak) / L) on the
    means of whole stick-slip teeth, else of bins of ``scale`` / 4; their scatter about
    the fit is the error scale); None when the fit finds no overshoot there (A within 3
    of its standard errors of 0) or does not converge. L is bounded to 1/4 .. 20
    ``scale``: it is asked only whether the relaxation is clearly slower."""
    s = np.maximum.accumulate(_travel(x_m))
    f = np.asarray(force_n, dtype=float)
    peak_s = float(window.numbers.get("peak_travel_m", math.nan))
    if not math.isfinite(peak_s):
        return None
    moving = s < s[-1] - 1e-3 * scale  # the samples while the stage moved
    after = moving & (s >= peak_s + scale)
    if np.count_nonzero(after) < 16:
        return None
    su, fu = s[after] - (peak_s + scale), f[after]
    ends = slips(fu)
    if ends.size > 8:  # stick-slip: whole teeth average the sawtooth out, bins do not
        c = np.concatenate([[0.0], np.cumsum(fu)])
        cs = np.concatenate([[0.0], np.cumsum(su)])
        lo, hi = ends[:-1] + 1, ends[1:] + 1
        m, u = (c[hi] - c[lo]) / (hi - lo), (cs[hi] - cs[lo]) / (hi - lo)
    else:
        means, counts = _bin_means(su, fu, scale / 4.0)
        ok = np.isfinite(means) & (counts > 0)
        u, m = (np.flatnonzero(ok) + 0.5) * scale / 4.0, means[ok]
    if m.size < 8:
        return None
    tail = float(np.median(m[len(m) // 2:]))

    def law(u_: np.ndarray, level: float, amp: float, length: float) -> np.ndarray:
        return level + amp * np.exp(-u_ / length)

    try:
        with np.errstate(over="ignore", invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", optimize.OptimizeWarning)
            coef, cov = optimize.curve_fit(
                law, u, m, p0=(tail, float(m[0]) - tail, scale),
                bounds=([-np.inf, -np.inf, scale / 4.0], [np.inf, np.inf, 20.0 * scale]),
                maxfev=2000)
    except (RuntimeError, ValueError):
        return None
    if not np.all(np.isfinite(cov)):
        return None
    amp, amp_se = float(coef[1]), math.sqrt(max(float(cov[1, 1]), 0.0))
    if not (amp > 0 and amp > 3.0 * amp_se):
        return None
    return float(coef[2]), math.sqrt(max(float(cov[2, 2]), 0.0))


def _window_at_scale(
    x_m: np.ndarray,
    force_n: np.ndarray,
    overshoot_scale_m: float,
    *,
    min_skip: float,
    margin: float,
    n_blocks: int,
    alpha: float,
    min_length_m: float | None,
    peak_search_m: float | None,
) -> SteadyWindow:
    """The rule of the module docstring at one overshoot scale."""
    x = np.asarray(x_m, dtype=float)
    f = np.asarray(force_n, dtype=float)
    if x.shape != f.shape or x.ndim != 1:
        raise AnalysisError(f"position and force differ in shape: {x.shape} vs {f.shape}")
    if x.size < 4 * n_blocks:
        raise AnalysisError(f"{x.size} samples are too few to find a steady window")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(f))):
        raise AnalysisError("position or force holds NaN or infinity")
    if not overshoot_scale_m > 0:
        raise AnalysisError(f"overshoot_scale_m must be > 0, got {overshoot_scale_m}")
    scale = float(overshoot_scale_m)
    s = _travel(x)
    if np.any(np.diff(s) < -0.01 * scale):
        raise AnalysisError("the stage position goes back and forth: not one pull")
    s = np.maximum.accumulate(s)
    # the stage stopped at the end: keep only up to the first sample at the final position
    n_end = int(np.searchsorted(s, s[-1] - 1e-3 * scale)) + 1
    at_rest = x.size - n_end
    if n_end < x.size:
        x, f, s = x[:n_end], f[:n_end], s[:n_end]
    if x.size < 4 * n_blocks:
        raise AnalysisError(f"{x.size} samples while the stage moved: too few for a window")
    total = float(s[-1])
    min_len = 3.0 * scale if min_length_m is None else float(min_length_m)
    width = scale / 4.0
    means, _ = _bin_means(s, f, width)

    # 1. peak of the binned force
    search = min(3.0 * scale if peak_search_m is None else float(peak_search_m), total / 2)
    n_search = max(int(np.ceil(search / width)), 1)
    head = np.where(np.isfinite(means[:n_search]), means[:n_search], -np.inf)
    peak_bin = int(np.argmax(head))
    peak_s = (peak_bin + 0.5) * width
    peak_index = min(int(np.searchsorted(s, peak_s)), s.size - 1)
    numbers: dict[str, float] = {
        "peak_travel_m": peak_s,
        "peak_force_n": float(head[peak_bin]),
        "overshoot_scale_m": scale,
        "bin_m": width,
        "min_skip": min_skip,
        "margin": margin,
        "alpha": alpha,
        "n_blocks": float(n_blocks),
        "samples_at_rest_dropped": float(at_rest),
    }

    # 2. MSER truncation
    first = int(np.ceil((peak_s + min_skip * scale) / width))
    last = int(np.floor((total - min_len - margin * scale) / width))
    if last < first:
        i0 = int(np.searchsorted(s, peak_s + min_skip * scale))
        if s.size - i0 < 4 * n_blocks:
            i0 = 0
        rule = (
            f"record too short: {total * 1e3:.2f} mm of travel, the rule needs "
            f"{(min_skip + margin) * scale * 1e3:.2f} mm past the peak at "
            f"{peak_s * 1e3:.2f} mm plus {min_len * 1e3:.2f} mm; no steady state established"
        )
        return SteadyWindow(
            start_m=float(x[i0]), end_m=float(x[-1]), start_index=i0, end_index=x.size,
            steady=False, peak_m=float(x[peak_index]), peak_index=peak_index, rule=rule,
            numbers=numbers,
        )
    cut, _scores = _mser(means, first, last)
    at_boundary = cut == last and last > first
    # 3. safety margin
    start_s = cut * width + margin * scale
    i0 = int(np.searchsorted(s, start_s))
    # 4. steady flag
    p_trend, p_first, drift = _drift_pvalues(s[i0:], f[i0:], n_blocks)
    steady = p_trend > alpha and p_first > alpha and not at_boundary
    numbers.update(
        {"mser_cut_travel_m": cut * width, "start_travel_m": float(s[i0]),
         "skip_after_peak_m": float(s[i0] - peak_s), "p_trend": p_trend,
         "p_first_block": p_first, "drift_over_window_n": drift,
         "mser_at_boundary": float(at_boundary)}
    )
    if steady:
        verdict = "no drift"
    elif at_boundary:
        verdict = "MSER wants to cut at the last allowed start (a trend to the end): NOT steady"
    else:
        verdict = "drift in the window: NOT steady"
    rule = (
        f"peak at {peak_s * 1e3:.2f} mm of travel; MSER cut at {cut * width * 1e3:.2f} mm, "
        f"+{margin:g} overshoot scales -> window from {s[i0] * 1e3:.2f} mm "
        f"({(s[i0] - peak_s) / scale:.1f} scales past the peak) to the end "
        f"({(total - s[i0]) * 1e3:.2f} mm); {verdict} (trend p={p_trend:.2g}, "
        f"first block p={p_first:.2g}, {n_blocks} blocks, alpha={alpha:g})"
    )
    return SteadyWindow(
        start_m=float(x[i0]), end_m=float(x[-1]), start_index=i0, end_index=x.size,
        steady=steady, peak_m=float(x[peak_index]), peak_index=peak_index, rule=rule,
        numbers=numbers,
    )


def steady_mean(
    force_n: np.ndarray,
    *,
    dt: float | None = None,
    x: np.ndarray | None = None,
    method: str = "blocking",
) -> Estimate:
    """Mean of the (already windowed, tared) force samples with the error of a mean of
    correlated samples: blocking by default, or ``method="iact"``.

    ``dt`` (s) or ``x`` (positions, m) only set the unit of the reported correlation scale.
    """
    f = np.asarray(force_n, dtype=float)
    spacing: float | None = None
    if dt is not None:
        spacing = float(dt)
    elif x is not None:
        xx = np.asarray(x, dtype=float)
        if xx.size != f.size:
            raise AnalysisError(f"x has {xx.size} samples, force {f.size}")
        spacing = float(abs(xx[-1] - xx[0]) / max(xx.size - 1, 1))
    return mean_estimate(f, method=method, spacing=spacing)


@dataclass(frozen=True)
class PullResult:
    """One pull: its steady window and its mean drag force (tare applied if given)."""

    window: SteadyWindow
    force: Estimate


def analyse_pull(
    x_m: np.ndarray,
    force_n: np.ndarray,
    *,
    overshoot_scale_m: float,
    dt: float | None = None,
    tare: Estimate | None = None,
    method: str = "blocking",
    **window_options: float,
) -> PullResult:
    """`steady_window` then `steady_mean` on it; ``tare`` (a mean at rest) is subtracted
    with its error when the samples were not tared."""
    window = steady_window(x_m, force_n, overshoot_scale_m=overshoot_scale_m, **window_options)
    xs = window.select(x_m)
    est = steady_mean(window.select(force_n), dt=dt, x=None if dt is not None else xs,
                      method=method)
    if tare is not None:
        est = apply_tare(est, tare)
    return PullResult(window=window, force=est)
