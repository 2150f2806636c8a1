"""Slow compaction of the packing under vibration, and the lid height that shows it.

phi(t_e) = phi_final - (phi_final - phi_initial) / (1 + b ln(1 + t_e / tau)) is the
logarithmic law of Knight et al. in an *effective time* t_e: the time the packing would
have spent at the maximal drive. t_e advances at rate (a_rms / a_max) ** p, so it stands
still without vibration and runs slower at weaker drive. Carrying t_e across pieces of a
vibration history makes compaction continue where it was and never reverse.
The rate uses the delivered vibration (the accelerometer rms), so a drive off the
resonance compacts less than the same voltage on it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .accelerometer import accel_rms, vibration_level
from .params import PackingModelError, PackingParams

__all__ = [
    "CompactionState",
    "DriveSegment",
    "VibrationHistory",
    "compaction_rate",
    "effective_time_for",
    "lid_height",
    "packing_fraction",
    "prepared_state",
]


def packing_fraction(params: PackingParams, effective_time: ArrayLike) -> NDArray[np.float64]:
    """Packing fraction after ``effective_time`` seconds at the maximal drive."""
    t = np.asarray(effective_time, dtype=float)
    if np.any(~np.isfinite(t)) or np.any(t < 0):
        raise PackingModelError(f"effective time must be finite and >= 0 s, got {t!r}")
    x = 1.0 + params.compaction_b * np.log1p(t / params.compaction_tau)
    return params.phi_final - (params.phi_final - params.phi_initial) / x


def effective_time_for(params: PackingParams, phi: float) -> float:
    """Inverse of :func:`packing_fraction`: the effective time that reaches ``phi``."""
    if not params.phi_initial <= phi < params.phi_final:
        raise PackingModelError(
            f"phi must be in [{params.phi_initial}, {params.phi_final}), got {phi!r}")
    x = (params.phi_final - params.phi_initial) / (params.phi_final - phi)
    return params.compaction_tau * math.expm1((x - 1.0) / params.compaction_b)


def lid_height(params: PackingParams, phi: ArrayLike) -> NDArray[np.float64]:
    """Height of the packing's surface above the cell floor [m]: grain mass conserved."""
    p = np.asarray(phi, dtype=float)
    volume = params.grain_mass / params.grain_density
    return volume / (p * params.cell_length * params.cell_width)


def compaction_rate(params: PackingParams, rms: float) -> float:
    """Effective seconds per second under vibration of accelerometer rms ``rms`` [m/s^2]."""
    level = vibration_level(params, rms)
    return level**params.compaction_exponent if level > 0 else 0.0


@dataclass(frozen=True)
class CompactionState:
    """Compaction memory: the effective time at the maximal drive accumulated so far."""

    effective_time: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.effective_time) or self.effective_time < 0:
            raise PackingModelError(
                f"effective_time must be finite and >= 0 s, got {self.effective_time!r}")

    def advanced(self, params: PackingParams, duration: float, rms: float) -> CompactionState:
        """State after ``duration`` seconds of vibration of accelerometer rms ``rms``."""
        if not math.isfinite(duration) or duration < 0:
            raise PackingModelError(f"duration must be >= 0 s, got {duration!r}")
        rate = compaction_rate(params, rms)
        return CompactionState(self.effective_time + rate * duration)

    def phi(self, params: PackingParams) -> float:
        """Packing fraction of this state."""
        return float(packing_fraction(params, self.effective_time))

    def lid_height(self, params: PackingParams) -> float:
        """Lid height of this state [m]."""
        return float(lid_height(params, self.phi(params)))


def prepared_state(params: PackingParams) -> CompactionState:
    """After the protocol's preparation: preparation_time at the maximal reference drive."""
    rms = float(accel_rms(params, params.drive_frequency_ref, params.drive_voltage_max))
    return CompactionState().advanced(params, params.preparation_time, rms)


@dataclass(frozen=True)
class DriveSegment:
    """From ``start`` [s] on (until the next segment), drive at ``voltage`` and ``frequency``.

    ``frequency`` None is the parameters' drive_frequency_ref.
    """

    start: float
    voltage: float
    frequency: float | None = None


class VibrationHistory:
    """Piecewise-constant piezo drive over absolute time, and the compaction it causes.

    Before the first segment the drive is off and the packing is in ``initial``.
    """

    def __init__(
        self,
        params: PackingParams,
        segments: Iterable[DriveSegment],
        initial: CompactionState | None = None,
    ) -> None:
        self.params = params
        ref = params.drive_frequency_ref
        self.segments = tuple(
            s if s.frequency is not None else DriveSegment(s.start, s.voltage, ref)
            for s in segments)
        self.initial = initial if initial is not None else CompactionState()
        starts = np.array([s.start for s in self.segments], dtype=float)
        if np.any(~np.isfinite(starts)) or np.any(np.diff(starts) <= 0):
            raise PackingModelError(
                f"segment starts must be finite and strictly increasing, got {starts!r}")
        self.starts = starts
        self.voltages = np.array([s.voltage for s in self.segments], dtype=float)
        self.frequencies = np.array([s.frequency for s in self.segments], dtype=float)
        self.rms = np.array(
            [float(accel_rms(params, s.frequency, s.voltage)) for s in self.segments])
        self.rates = np.array([compaction_rate(params, r) for r in self.rms])
        # Effective time at each segment start: sums of rate * duration of earlier ones.
        te = np.full(len(self.segments), self.initial.effective_time)
        if len(self.segments) > 1:
            te[1:] += np.cumsum(self.rates[:-1] * np.diff(starts))
        self.te_starts = te

    def segment_index(self, t: ArrayLike) -> NDArray[np.intp]:
        """Index of the segment in force at each time (-1 before the first)."""
        return np.searchsorted(self.starts, np.asarray(t, dtype=float), side="right") - 1

    def effective_time(self, t: ArrayLike) -> NDArray[np.float64]:
        """Effective compaction time at absolute times ``t`` [s]; vectorised."""
        tt = np.asarray(t, dtype=float)
        if not self.segments:
            return np.full(tt.shape, self.initial.effective_time)
        k = self.segment_index(tt)
        kc = np.maximum(k, 0)
        te = self.te_starts[kc] + self.rates[kc] * (tt - self.starts[kc])
        return np.where(k >= 0, te, self.initial.effective_time)

    def state_at(self, t: float) -> CompactionState:
        """Compaction state at time ``t``."""
        return CompactionState(float(self.effective_time(t)))

    def phi(self, t: ArrayLike) -> NDArray[np.float64]:
        """Packing fraction at times ``t``."""
        return packing_fraction(self.params, self.effective_time(t))

    def lid_height(self, t: ArrayLike) -> NDArray[np.float64]:
        """Lid height at times ``t`` [m]."""
        return lid_height(self.params, self.phi(t))

    def drive_at(self, t: float) -> DriveSegment:
        """The drive in force at time ``t`` (voltage 0 before the first segment)."""
        k = int(self.segment_index(t))
        if k < 0:
            return DriveSegment(-math.inf, 0.0, self.params.drive_frequency_ref)
        return self.segments[k]
