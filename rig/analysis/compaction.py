"""Preparation: packing fraction from the lid height, its plateau, and the frequency
response of the packing (accelerometer rms against drive frequency, figure 2).

Packing fraction: phi = mass / (rho L W h_bed), h_bed = h_lid - offset (the offset is
the lid-sensor reading of an empty cell's floor, or whatever maps the reading to the bed
height). Plateau: the first time t such that over every window [t', t' + window] with
t' >= t the straight-line change of the signal stays below the tolerance (a linear fit
per window, so the noise averages; "stays" so a pause in the compaction is not taken for
its end). Frequency response: the rms of each frequency's accelerometer samples (mean
removed), averaged over repeated frequencies; the peak by a parabola through the largest
point and its two neighbours (np.polyfit in f), the vertex kept only inside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from rig.analysis.estimate import AnalysisError


def bed_height(h_lid_m: np.ndarray | float, *, offset_m: float) -> np.ndarray:
    """h_bed = h_lid - offset (m)."""
    return np.asarray(h_lid_m, dtype=float) - float(offset_m)


def packing_fraction(
    h_lid_m: np.ndarray | float,
    *,
    mass_kg: float,
    rho_kg_m3: float,
    length_m: float,
    width_m: float,
    offset_m: float = 0.0,
) -> np.ndarray:
    """phi = mass / (rho L W h_bed) for each lid height."""
    h = bed_height(h_lid_m, offset_m=offset_m)
    if np.any(h <= 0):
        raise AnalysisError("the bed height (lid height - offset) must be > 0")
    if min(mass_kg, rho_kg_m3, length_m, width_m) <= 0:
        raise AnalysisError("mass, density, length and width must be > 0")
    return mass_kg / (rho_kg_m3 * length_m * width_m * h)


@dataclass(frozen=True)
class Plateau:
    """``reached``: a plateau was found; ``t_start_s``/``index``: where it starts;
    ``value``: the signal's mean over the plateau; ``change``: the largest straight-line
    change over a window inside it (same unit as the signal)."""

    reached: bool
    t_start_s: float
    index: int
    value: float
    change: float
    rule: str


def plateau(
    t_s: np.ndarray,
    y: np.ndarray,
    *,
    window_s: float,
    tolerance: float,
    step_s: float | None = None,
) -> Plateau:
    """Where ``y`` (lid height, packing fraction, ...) stops changing: see module doc.
    Windows start every ``step_s`` (window / 4 by default)."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(y, dtype=float)
    if t.shape != v.shape or t.ndim != 1:
        raise AnalysisError(f"time and signal differ in shape: {t.shape} vs {v.shape}")
    if not window_s > 0 or not tolerance > 0:
        raise AnalysisError("window_s and tolerance must be > 0")
    step = window_s / 4.0 if step_s is None else float(step_s)
    starts = np.arange(t[0], t[-1] - window_s + 1e-12 * window_s, step)
    rule = f"straight-line change over {window_s:g} s below {tolerance:g} from then on"
    changes = []
    for t0 in starts:
        sel = (t >= t0) & (t <= t0 + window_s)
        if np.count_nonzero(sel) < 3:
            changes.append(math.inf)
            continue
        fit = stats.linregress(t[sel], v[sel])
        changes.append(abs(fit.slope) * window_s)
    ch = np.array(changes)
    ok = ch < tolerance
    if ch.size == 0 or not ok[-1]:
        return Plateau(False, math.nan, -1, math.nan,
                       float(ch[-1]) if ch.size else math.nan, rule + ": not reached")
    # first start from which every later window is flat
    bad = np.flatnonzero(~ok)
    k = int(bad[-1] + 1) if bad.size else 0
    t0 = float(starts[k])
    i0 = int(np.searchsorted(t, t0))
    return Plateau(True, t0, i0, float(v[i0:].mean()), float(ch[k:].max()), rule)


def accel_rms(accel_m_s2: np.ndarray) -> float:
    """rms of the accelerometer samples about their mean (m/s^2)."""
    a = np.asarray(accel_m_s2, dtype=float)
    if a.size < 2:
        raise AnalysisError("at least two accelerometer samples are needed")
    return float(np.sqrt(np.mean((a - a.mean()) ** 2)))


@dataclass(frozen=True)
class FrequencyResponse:
    """rms acceleration (m/s^2) per drive frequency (Hz, ascending) and the peak.
    ``peak_on_edge``: the largest rms is at the first or last frequency (no vertex)."""

    frequencies_hz: tuple[float, ...]
    rms_m_s2: tuple[float, ...]
    count: tuple[int, ...]
    peak_hz: float
    peak_rms_m_s2: float
    peak_on_edge: bool
    method: str


def frequency_response(
    frequencies_hz: np.ndarray, rms_m_s2: np.ndarray
) -> FrequencyResponse:
    """Summarise rms acceleration against frequency (repeated frequencies averaged) and
    locate the peak by a local parabola (see module doc)."""
    f = np.asarray(frequencies_hz, dtype=float)
    r = np.asarray(rms_m_s2, dtype=float)
    if f.shape != r.shape or f.ndim != 1 or f.size == 0:
        raise AnalysisError("frequencies and rms must be 1-d arrays of one length")
    uf, inv = np.unique(f, return_inverse=True)
    counts = np.bincount(inv)
    mean_r = np.bincount(inv, weights=r) / counts
    i = int(np.argmax(mean_r))
    if i == 0 or i == uf.size - 1:
        return FrequencyResponse(
            tuple(uf.tolist()), tuple(mean_r.tolist()), tuple(counts.tolist()),
            float(uf[i]), float(mean_r[i]), True,
            "largest rms at the edge of the frequencies scanned: no parabola",
        )
    fx, ry = uf[i - 1 : i + 2], mean_r[i - 1 : i + 2]
    a, b, c = np.polyfit(fx, ry, 2)
    fv = -b / (2 * a) if a < 0 else uf[i]
    if not fx[0] <= fv <= fx[-1]:
        fv = uf[i]
    peak = float(np.polyval([a, b, c], fv))
    return FrequencyResponse(
        tuple(uf.tolist()), tuple(mean_r.tolist()), tuple(counts.tolist()), float(fv),
        peak, False,
        f"parabola through {fx[0]:g}, {fx[1]:g}, {fx[2]:g} Hz",
    )
