"""The buried accelerometer: the packing's response to the square-wave piezo drive.

A square wave of amplitude u (= voltage / Vmax) holds the odd harmonics n = 1, 3, 5 ...
with amplitudes (4 / pi) u / n. Each passes through one damped resonance of the packing,
a band-pass H(f) = (i r / Q) / (1 - r^2 + i r / Q), r = f / f_peak, of unit peak gain at
f_peak (the accelerometer's resonance, figure 2). The overall gain is calibrated so that
the rms at the maximal drive at the reference frequency is accel_rms_max (0.35 g).
The response is linear in the voltage and steady (no transient after a change of drive).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .params import PackingModelError, PackingParams

__all__ = [
    "accel_rms",
    "agitation_energy",
    "bandpass",
    "harmonic_orders",
    "harmonics",
    "vibration_level",
]


def harmonic_orders(params: PackingParams) -> NDArray[np.int64]:
    """Odd harmonic orders 1, 3, 5 ... of the square drive that are simulated."""
    return np.arange(1, 2 * params.square_harmonics, 2)


def bandpass(params: PackingParams, frequency: ArrayLike) -> NDArray[np.complex128]:
    """Complex response of the packing's resonance at ``frequency`` [Hz] (unit peak)."""
    f = np.asarray(frequency, dtype=float)
    r = f / params.accel_peak_frequency
    damping = 1j * r / params.accel_quality
    return damping / (1.0 - r * r + damping)


def _unit_rms(params: PackingParams, frequency: NDArray[np.float64]) -> NDArray[np.float64]:
    """rms of the response to a unit square wave, all simulated harmonics summed."""
    n = harmonic_orders(params)
    amp = (4.0 / (math.pi * n)) * np.abs(bandpass(params, frequency[..., None] * n))
    return np.sqrt(0.5 * np.sum(amp * amp, axis=-1))


@functools.lru_cache(maxsize=64)
def _gain(params: PackingParams) -> float:
    # Calibration: accel_rms_max at the maximal drive at the reference frequency.
    ref = _unit_rms(params, np.asarray(params.drive_frequency_ref, dtype=float))
    return params.accel_rms_max / float(ref)


def _check_drive(params: PackingParams, frequency: NDArray[np.float64], voltage: float) -> None:
    if not math.isfinite(voltage) or not 0.0 <= voltage <= params.drive_voltage_max:
        raise PackingModelError(
            f"drive voltage must be in 0..{params.drive_voltage_max} V, got {voltage!r}")
    if not np.all(np.isfinite(frequency)) or np.any(frequency <= 0):
        raise PackingModelError(f"drive frequency must be > 0 Hz, got {frequency!r}")


def harmonics(
    params: PackingParams, frequency: float, voltage: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(frequencies [Hz], amplitudes [m/s^2], phases [rad]) of the accelerometer signal.

    The signal is sum_k amplitude_k * sin(2 pi frequency_k t + phase_k) for a drive
    sin-phase square wave starting at t = 0.
    """
    f = np.asarray(frequency, dtype=float)
    _check_drive(params, f, voltage)
    n = harmonic_orders(params)
    h = bandpass(params, float(f) * n)
    u = voltage / params.drive_voltage_max
    amplitude = _gain(params) * u * (4.0 / (math.pi * n)) * np.abs(h)
    return float(f) * n.astype(float), amplitude, np.angle(h)


def accel_rms(params: PackingParams, frequency: ArrayLike, voltage: float) -> NDArray[np.float64]:
    """Accelerometer rms [m/s^2] for the drive (frequency [Hz], voltage [V]); vectorised."""
    f = np.asarray(frequency, dtype=float)
    _check_drive(params, f, voltage)
    return _gain(params) * (voltage / params.drive_voltage_max) * _unit_rms(params, f)


def agitation_energy(
    params: PackingParams, frequency: ArrayLike, voltage: float | None = None
) -> NDArray[np.float64]:
    """Figure 2's quantity: mean square acceleration [m^2/s^4] against drive frequency.

    Defaults to the maximal drive voltage, as in the paper.
    """
    v = params.drive_voltage_max if voltage is None else voltage
    rms = accel_rms(params, frequency, v)
    return rms * rms


def vibration_level(params: PackingParams, rms: float) -> float:
    """Delivered vibration relative to the maximal drive: a_rms / accel_rms_max (>= 0)."""
    if not math.isfinite(rms) or rms < 0:
        raise PackingModelError(f"accelerometer rms must be >= 0 m/s^2, got {rms!r}")
    return rms / params.accel_rms_max
