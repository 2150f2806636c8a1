"""Sensor calibrations the driver applies after DAQmx: force tare/gain, lid curve, g."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rig.errors import ConfigError, DaqError


@dataclass(frozen=True)
class LidCurve:
    """Lid sensor voltage -> lid height, a monotone table interpolated piecewise-linearly.

    Voltages must increase strictly; heights must be strictly monotone (either way).
    A voltage outside the table is an error, never an extrapolation.
    """

    volts: tuple[float, ...]
    metres: tuple[float, ...]

    def __post_init__(self) -> None:
        v = np.asarray(self.volts, dtype=float)
        h = np.asarray(self.metres, dtype=float)
        if v.ndim != 1 or v.shape != h.shape or v.size < 2:
            raise ConfigError(f"lid calibration needs two equal lists of >= 2 points, got "
                              f"{len(self.volts)} volts and {len(self.metres)} heights")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(h))):
            raise ConfigError("lid calibration points must be finite numbers")
        if not np.all(np.diff(v) > 0):
            raise ConfigError(f"lid calibration volts must increase strictly: {self.volts}")
        dh = np.diff(h)
        if not (np.all(dh > 0) or np.all(dh < 0)):
            raise ConfigError(f"lid calibration heights must be strictly monotone: "
                              f"{self.metres}")

    @classmethod
    def from_points(cls, volts: Sequence[float], metres: Sequence[float]) -> LidCurve:
        return cls(tuple(float(x) for x in volts), tuple(float(x) for x in metres))

    def height(self, volts: np.ndarray) -> np.ndarray:
        """Heights [m] of voltages [V]; DaqError if any voltage is outside the table."""
        v = np.asarray(volts, dtype=float)
        lo, hi = self.volts[0], self.volts[-1]
        if v.size and (v.min() < lo or v.max() > hi):
            bad = v.min() if v.min() < lo else v.max()
            raise DaqError(f"lid sensor read {bad:.6g} V, outside its calibration table "
                           f"[{lo:.6g}, {hi:.6g}] V: the lid is beyond the calibrated range "
                           "or the sensor is disconnected")
        return np.interp(v, self.volts, self.metres)

    def volts_at(self, metres: np.ndarray) -> np.ndarray:
        """The inverse: voltages [V] at heights [m] inside the table."""
        h = np.asarray(metres, dtype=float)
        if self.metres[0] < self.metres[-1]:
            return np.interp(h, self.metres, self.volts)
        return np.interp(h, self.metres[::-1], self.volts[::-1])
