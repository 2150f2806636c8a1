"""Sampled signals of the three sensors: force probe, lid height, buried accelerometer.

Every request names a channel, a start, a length and a sample rate; samples sit on the
absolute grid t_n = n / rate, and sample n depends only on (seed, channel, n, the pull
or drive history), never on the request: a sub-span gives the same samples as the same
span of a longer request. Work is O(samples) and vectorised; the only Python loops run
over random-number blocks and drive segments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from .accelerometer import accel_rms, harmonics, vibration_level
from .compaction import VibrationHistory
from .drag import DragModel, SteadyDrag
from .noise import Stream, _normal, saw_mid
from .params import PackingModelError, PackingParams

__all__ = ["Pull", "SignalGenerator", "sample_grid"]

FORCE, LID, ACCEL = 1, 2, 3  # channel numbers in the random-stream keys
_SENSOR, _SLIPS, _KNOTS, _RUN = 0, 1, 2, 3  # sub-streams
_BLOCK = 4096  # samples per aligned block of the accelerometer synthesis
_CHUNK = 1 << 16  # force samples computed together


def sample_grid(t0: float, span: float, rate: float) -> tuple[int, int]:
    """(first sample index, count) of the request; t0 and span must fit the rate's grid."""
    if not math.isfinite(rate) or rate <= 0:
        raise PackingModelError(f"sample rate must be > 0 S/s, got {rate!r}")
    if not math.isfinite(span) or span < 0:
        raise PackingModelError(f"span must be >= 0 s, got {span!r}")
    if not math.isfinite(t0):
        raise PackingModelError(f"t0 must be finite, got {t0!r}")
    first, count = t0 * rate, span * rate
    n0, n = round(first), round(count)
    if abs(first - n0) > 1e-6 * max(1.0, abs(first)) or abs(count - n) > 1e-6 * max(1.0, count):
        raise PackingModelError(
            f"t0={t0!r} s and span={span!r} s must be whole numbers of samples at {rate!r} S/s")
    return int(n0), int(n)


def _rate_key(rate: float) -> int:
    return round(rate * 1000.0)  # mS/s: distinct rates get distinct noise


@dataclass(frozen=True)
class Pull:
    """One constant-velocity pull: the stage starts at ``start`` [s] and moves at ``velocity``.

    voltage, frequency: piezo drive held during the pull [V, Hz]; frequency None is
        the parameters' drive_frequency_ref.
    bead_diameter: None for the wire alone [m]. depth: None for the wire depth [m].
    phi: packing fraction for the confining pressure, None for the prepared packing.
    travel: the stage stops after this distance [m] (None: never).
    realization: independent repeats of a pull differ only by this number.
    """

    start: float
    velocity: float
    voltage: float = 0.0
    frequency: float | None = None
    bead_diameter: float | None = None
    depth: float | None = None
    phi: float | None = None
    travel: float | None = None
    realization: int = 0

    def __post_init__(self) -> None:
        if not math.isfinite(self.velocity) or self.velocity <= 0:
            raise PackingModelError(f"pull velocity must be > 0 m/s, got {self.velocity!r}")
        if not math.isfinite(self.start):
            raise PackingModelError(f"pull start must be finite, got {self.start!r}")
        if self.travel is not None and not self.travel > 0:
            raise PackingModelError(f"pull travel must be > 0 m, got {self.travel!r}")
        if self.realization < 0:
            raise PackingModelError(
                f"pull realization must be >= 0, got {self.realization!r}")


class SignalGenerator:
    """Turns the packing model into sampled sensor signals, statelessly."""

    def __init__(self, params: PackingParams, drag: DragModel, seed: int = 0) -> None:
        self.params = params
        self.drag = drag
        self.seed = seed
        Stream(seed, ())  # validates the seed now rather than at the first request
        self._pulls: dict[Pull, tuple[SteadyDrag, float, float]] = {}
        self._force_args: dict[tuple[Pull, int], tuple] = {}
        self._incs: dict[tuple[float, float, int], tuple[NDArray[np.float64], ...]] = {}

    def warm_up(self) -> None:
        """Load the compiled sample kernels now: numba's first call in a process costs
        ~0.3 s, which a server should pay at start rather than in a client's first read."""
        out = np.empty(1)
        _force_kernel(out, 0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                      np.uint64(1), 1.0, 1.0, np.uint64(2), 1.0, 1.0, np.uint64(3))
        _lid_kernel(out, 0, 1.0, np.zeros(1), np.zeros(1), np.zeros(1), 0.0, 0.6, 0.5, 1.0,
                    1.0, 1.0, 1.0, 1.0, 1.0, np.uint64(4))
        table = np.zeros((1, _BLOCK))
        _harmonic_kernel(out, 0, 1.0, 1.0, 0.0, 0.0, np.ones(1), np.zeros(1), table, table)
        Stream(self.seed, (0,)).add_normal_range(out, 0, 1.0)

    # --- force probe --------------------------------------------------------------------
    def pull_rms(self, pull: Pull) -> float:
        """Accelerometer rms delivered during the pull [m/s^2]."""
        return self._pull(pull)[2]

    def model_drag(self, pull: Pull) -> SteadyDrag:
        """The model's steady drag for the pull (no run-to-run scatter)."""
        return self._pull(pull)[0]

    def run_factor(self, pull: Pull) -> float:
        """This realization's relative departure of the steady force from the model."""
        return self._pull(pull)[1]

    def steady_force(self, pull: Pull) -> float:
        """Steady mean force this realization of the pull shows [N]."""
        drag, factor, _ = self._pull(pull)
        return drag.total * factor

    def _pull(self, pull: Pull) -> tuple[SteadyDrag, float, float]:
        # What a pull needs before its samples, computed once: a DAQ asks many blocks.
        hit = self._pulls.get(pull)
        if hit is None:
            if len(self._pulls) > 4096:
                self._pulls.clear()
            f = self.params.drive_frequency_ref if pull.frequency is None else pull.frequency
            rms = float(accel_rms(self.params, f, pull.voltage))
            drag = self.drag.steady(pull.velocity, rms, frequency=f,
                                    bead_diameter=pull.bead_diameter, depth=pull.depth,
                                    phi=pull.phi)
            z = Stream(self.seed, (FORCE, _RUN, pull.realization), block=1).normal_at(
                np.zeros(1, np.int64))
            factor = max(0.1, 1.0 + self.params.run_scatter * float(z[0]))
            hit = self._pulls[pull] = (drag, factor, rms)
        return hit

    def force_samples(self, pull: Pull, first: int, count: int, rate: float,
                      out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Force-probe samples first .. first + count - 1 at ``rate`` [N] (into ``out``,
        a contiguous float64 array of ``count``, when given)."""
        if out is None:
            out = np.empty(count)
        elif out.shape != (count,) or out.dtype != np.float64 or not out.flags.c_contiguous:
            raise PackingModelError(f"out must be a contiguous float64 array of {count}")
        if count:
            _force_kernel(out, first, float(rate), *self._force_constants(pull, rate))
        return out

    def _force_constants(self, pull: Pull, rate: float) -> tuple:
        """The per-pull numbers of the force kernel, computed once per (pull, rate)."""
        key = (pull, _rate_key(rate))
        hit = self._force_args.get(key)
        if hit is not None:
            return hit
        if len(self._force_args) > 4096:
            self._force_args.clear()
        p = self.params
        drag = self.model_drag(pull)
        k = self.run_factor(pull)
        wire, bead = drag.wire * k, drag.bead * k
        total = wire + bead
        level = min(1.0, vibration_level(p, self.pull_rms(pull)))
        saw = total * (1.0 - level) * p.slip_amplitude if level < 1.0 else 0.0
        fluct = total * level * p.vibrated_fluctuation if level > 0.0 else 0.0
        slips = Stream(self.seed, (FORCE, _SLIPS, pull.realization)).uniform_hash
        knots = Stream(self.seed, (FORCE, _KNOTS, pull.realization)).normal_hash
        noise = Stream(self.seed, (FORCE, _SENSOR, pull.realization, _rate_key(rate)))
        travel = math.inf if pull.travel is None else float(pull.travel)
        # An overshoot term is left out where its amplitude or force is zero.
        w_amp = p.wire_overshoot * wire if p.wire_overshoot > 0 and wire > 0 else 0.0
        b_amp = p.bead_overshoot * bead if p.bead_overshoot > 0 and bead > 0 else 0.0
        hit = (float(pull.start), float(pull.velocity), travel, total,
               w_amp, float(p.wire_relax_length), b_amp, float(p.bead_relax_length),
               float(p.rise_length), saw if p.slip_amplitude > 0 else 0.0,
               float(p.slip_spacing), slips, fluct if p.vibrated_fluctuation > 0 else 0.0,
               float(p.fluctuation_length), knots, float(p.creep_time),
               float(p.force_noise), noise.normal_hash)
        self._force_args[key] = hit
        return hit

    def force(self, pull: Pull, t0: float, span: float, rate: float) -> NDArray[np.float64]:
        """Force-probe signal over [t0, t0 + span) at ``rate`` S/s [N]."""
        first, count = sample_grid(t0, span, rate)
        return self.force_samples(pull, first, count, rate)

    # --- lid height ---------------------------------------------------------------------
    def lid_samples(
        self, history: VibrationHistory, first: int, count: int, rate: float
    ) -> NDArray[np.float64]:
        """Lid-height samples [m]: compaction under the drive history plus sensor noise."""
        p = self.params
        h = np.empty(count)
        if count:
            noise = Stream(self.seed, (LID, _SENSOR, _rate_key(rate))).normal_hash
            _lid_kernel(h, first, float(rate), history.starts, history.te_starts,
                        history.rates, float(history.initial.effective_time),
                        float(p.phi_final), float(p.phi_initial), float(p.compaction_b),
                        float(p.compaction_tau), float(p.grain_mass / p.grain_density),
                        float(p.cell_length), float(p.cell_width),
                        float(p.lid_noise) if p.lid_noise > 0 else 0.0, noise)
        return h

    def lid(self, history: VibrationHistory, t0: float, span: float, rate: float
            ) -> NDArray[np.float64]:
        """Lid-height signal over [t0, t0 + span) at ``rate`` S/s [m]."""
        first, count = sample_grid(t0, span, rate)
        return self.lid_samples(history, first, count, rate)

    # --- accelerometer ------------------------------------------------------------------
    def accel_samples(
        self, history: VibrationHistory, first: int, count: int, rate: float
    ) -> NDArray[np.float64]:
        """Accelerometer samples [m/s^2]: harmonics of the square drive plus sensor noise.

        The drive phase runs on continuously across changes of frequency.
        """
        out = np.zeros(count)
        if history.segments:
            cycles0 = _cycles_at_starts(history)
            for lo in range(0, count, _CHUNK):  # chunks keep temporaries small
                hi = min(count, lo + _CHUNK)
                self._accel_chunk(history, cycles0, first + lo, rate, out[lo:hi])
        if self.params.accel_noise > 0:
            key = (ACCEL, _SENSOR, _rate_key(rate))
            Stream(self.seed, key).add_normal_range(out, first, self.params.accel_noise)
        return out

    def _accel_chunk(self, history: VibrationHistory, cycles0: NDArray[np.float64], first: int,
                     rate: float, out: NDArray[np.float64]) -> None:
        """Harmonics at samples first .. first + out.size - 1, written into out (zeros)."""
        t = np.arange(first, first + out.size, dtype=np.int64) / rate
        seg = history.segment_index(t)
        ks = np.arange(seg[0], seg[-1] + 1)
        bounds = np.searchsorted(seg, np.append(ks, ks[-1] + 1))
        for j, k in enumerate(ks):
            lo, hi = int(bounds[j]), int(bounds[j + 1])
            if k < 0 or hi == lo or history.voltages[k] == 0:
                continue
            self._harmonic_sum(history, int(k), float(cycles0[k]), first + lo, hi - lo,
                               rate, out[lo:hi])

    def _harmonic_sum(
        self, history: VibrationHistory, k: int, cycles0: float, first: int, count: int,
        rate: float, out: NDArray[np.float64],
    ) -> None:
        """Drive segment k's harmonics at samples first .. first + count - 1, into out.

        Samples are laid out in blocks aligned on absolute index multiples of _BLOCK;
        within a block, sin(a + b) = sin a cos b + cos a sin b with tables of cos b and
        sin b, so there is no transcendental per sample and sample n's value depends
        only on n (same blocks whatever the request).
        """
        f = float(history.frequencies[k])
        _, amp, phase = harmonics(self.params, f, float(history.voltages[k]))
        cos_inc, sin_inc = self._increments(f, rate, len(amp))
        _harmonic_kernel(out, first, rate, f, float(history.starts[k]), cycles0,
                         np.ascontiguousarray(amp, dtype=np.float64),
                         np.ascontiguousarray(phase, dtype=np.float64), cos_inc, sin_inc)

    def _increments(self, f: float, rate: float, harmonics: int
                    ) -> tuple[NDArray[np.float64], ...]:
        """cos and sin of each harmonic's phase step from a block's first sample."""
        key = (f, rate, harmonics)
        hit = self._incs.get(key)
        if hit is None:
            if len(self._incs) > 64:
                self._incs.clear()
            step = np.arange(_BLOCK) * (f / rate)
            order = 2 * np.arange(harmonics) + 1
            inc = 2.0 * np.pi * np.mod(order[:, None] * step[None, :], 1.0)
            hit = self._incs[key] = (np.cos(inc), np.sin(inc))
        return hit

    def accel(self, history: VibrationHistory, t0: float, span: float, rate: float
              ) -> NDArray[np.float64]:
        """Accelerometer signal over [t0, t0 + span) at ``rate`` S/s [m/s^2]."""
        first, count = sample_grid(t0, span, rate)
        return self.accel_samples(history, first, count, rate)


def _cycles_at_starts(history: VibrationHistory) -> NDArray[np.float64]:
    """Drive phase (in cycles, modulo 1) at each segment start, continuous across them."""
    if len(history.segments) < 2:
        return np.zeros(len(history.segments))
    steps = history.frequencies[:-1] * np.diff(history.starts)
    return np.concatenate([[0.0], np.mod(np.cumsum(steps), 1.0)])


_FAR = -(2**62)  # no cell or knot yet


@njit(cache=True, nogil=True)
def _force_kernel(out: NDArray[np.float64], first: int, rate: float, start: float,
                  velocity: float, travel: float, total: float, w_amp: float, w_len: float,
                  b_amp: float, b_len: float, rise: float, saw: float, spacing: float,
                  h_slips: np.uint64, fluct: float, flen: float, h_knots: np.uint64,
                  creep: float, noise: float, h_noise: np.uint64) -> None:
    """Force samples first .. first + out.size - 1 [N], one pass, written into out.

    Sample n at t = n / rate: zero before the start, then the moving force at travel
    x = (t - start) V (start-up transient, steady mean, fluctuations), and after the
    stop the force held at x = travel creeping away; plus the probe's own noise. Each
    sample depends on n alone; the slips and knots around the last sample are kept.
    """
    t_stop = start + travel / velocity
    held = math.nan
    cell = knot = np.int64(_FAR)
    p_prev = p_here = p_next = g0 = g1 = 0.0
    for i in range(out.size):
        n = first + i
        t = n / rate
        if t < start:
            f = 0.0
        else:
            moving = t < t_stop
            if not moving and not math.isnan(held):
                f = held * math.exp((t_stop - t) / creep)
            else:
                x = (t - start) * velocity if moving else travel
                f = total
                if w_amp != 0.0 and x < 40.0 * w_len:  # else below round-off
                    f += math.exp(x * (-1.0 / w_len)) * w_amp
                if b_amp != 0.0 and x < 40.0 * b_len:
                    f += math.exp(x * (-1.0 / b_len)) * b_amp
                if saw != 0.0:
                    cell, p_prev, p_here, p_next, mid = saw_mid(
                        h_slips, x, spacing, cell, p_prev, p_here, p_next)
                    f += (x - mid) * (1.0 / spacing) * saw
                if fluct != 0.0:
                    pos = x / flen
                    k = np.int64(math.floor(pos))
                    if k != knot:
                        g0 = g1 if k == knot + 1 else _normal(h_knots, k)
                        g1 = _normal(h_knots, k + 1)
                        knot = k
                    s = pos - k
                    f += ((1.0 - s) * g0 + s * g1) / math.sqrt((1.0 - s) ** 2 + s * s) * fluct
                if x < 40.0 * rise:
                    f *= -math.expm1(x * (-1.0 / rise))
                if not moving:
                    held = f
                    f = held * math.exp((t_stop - t) / creep)
        if noise > 0.0:
            f += noise * _normal(h_noise, n)
        out[i] = f


@njit(cache=True, nogil=True)
def _harmonic_kernel(out: NDArray[np.float64], first: int, rate: float, f: float,
                     seg_start: float, cycles0: float, amp: NDArray[np.float64],
                     phase: NDArray[np.float64], cos_inc: NDArray[np.float64],
                     sin_inc: NDArray[np.float64]) -> None:
    """out[j] = sum_h amp_h sin(2 pi (2h + 1) cycles(n) + phase_h), n = first + j.

    The drive phase (cycles) at each _BLOCK-aligned block's first sample, then the
    per-harmonic steps from the tables: two multiply-adds per harmonic and sample.
    """
    count = out.size
    nh = amp.size
    s_start = np.empty(nh)
    c_start = np.empty(nh)
    b0 = first // _BLOCK
    b1 = (first + count - 1) // _BLOCK
    for b in range(b0, b1 + 1):
        anchor = b * _BLOCK
        cyc = f * (anchor / rate - seg_start) + cycles0
        cyc -= math.floor(cyc)
        for h in range(nh):
            x = (2 * h + 1) * cyc
            start = 2.0 * math.pi * (x - math.floor(x)) + phase[h]
            s_start[h] = amp[h] * math.sin(start)
            c_start[h] = amp[h] * math.cos(start)
        lo = max(first, anchor)
        hi = min(first + count, anchor + _BLOCK)
        for n in range(lo, hi):
            i = n - anchor
            y = 0.0
            for h in range(nh):
                y += s_start[h] * cos_inc[h, i]
                y += c_start[h] * sin_inc[h, i]
            out[n - first] = y


@njit(cache=True, nogil=True)
def _lid_kernel(out: NDArray[np.float64], first: int, rate: float,
                starts: NDArray[np.float64], te_starts: NDArray[np.float64],
                rates: NDArray[np.float64], te_initial: float, phi_final: float,
                phi_initial: float, b: float, tau: float, volume: float, length: float,
                width: float, noise: float, h_noise: np.uint64) -> None:
    """Lid height [m] at samples first .. first + out.size - 1, plus sensor noise.

    The same arithmetic as VibrationHistory.lid_height, one pass: effective time in the
    drive segment in force (samples are in time order, so the segment only moves on),
    packing fraction by the logarithmic law, height from the conserved grain volume.
    """
    k = -1
    nseg = starts.size
    for i in range(out.size):
        n = first + i
        t = n / rate
        if k >= 0 and t < starts[k]:
            k = -1  # cannot happen in time order; keeps the search correct anyway
        while k + 1 < nseg and starts[k + 1] <= t:
            k += 1
        te = te_starts[k] + rates[k] * (t - starts[k]) if k >= 0 else te_initial
        phi = phi_final - (phi_final - phi_initial) / (1.0 + b * math.log1p(te / tau))
        h = volume / (phi * length * width)
        if noise > 0.0:
            h += noise * _normal(h_noise, n)
        out[i] = h
