"""Interlocks: conditions on what the sensors read that stop a unit (principle 5).

A trip is an exception carrying its fault kind; the engine applies the protocol's
policy for that kind (suspend, skip the unit, retry, abort) and records it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rig.errors import RigError

STANDARD_GRAVITY = 9.80665


class InterlockTrip(RigError):
    """A sensor reading left its allowed range; ``kind`` names the fault policy to apply."""

    def __init__(self, kind: str, message: str, value: float | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.value = value


@dataclass(frozen=True)
class Limits:
    """What the interlocks allow (SI). None disables a check.

    ``accel_band`` applies while the piezos are driven at the rig's maximal level (the
    preparation level the band was written for); ``hysteresis`` shrinks the band for
    recovery, so a reading on the edge does not trip and recover over and over.
    """

    force_limit_n: float | None = None
    accel_band: tuple[float, float] | None = None  # m/s^2 rms at full drive
    lid_jump_m: float | None = None
    hysteresis: float = 0.1  # fraction of the band width
    settle_s: float = 60.0


class Interlocks:
    """Checks each block (and each accelerometer snapshot) against `Limits`."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        self._lid_ref: float | None = None

    def reset_lid(self) -> None:
        """Forget the last lid height (a new acquisition, e.g. after a pull moved it)."""
        self._lid_ref = None

    def check_force(self, force: np.ndarray | None) -> None:
        lim = self.limits.force_limit_n
        if lim is None or force is None or force.size == 0:
            return
        peak = float(np.max(np.abs(force)))
        if peak > lim:
            raise InterlockTrip("overload", f"the drag reached {peak:.4g} N, above the tension "
                                f"limit (M2 - M1) g = {lim:.4g} N: M2 would lift off the "
                                "probe; the stage was stopped", peak)

    def check_lid(self, lid: np.ndarray | None) -> None:
        jump = self.limits.lid_jump_m
        if jump is None or lid is None or lid.size == 0:
            return
        mean = float(np.mean(lid))
        if self._lid_ref is not None and abs(mean - self._lid_ref) > jump:
            ref, self._lid_ref = self._lid_ref, None
            raise InterlockTrip("lid_jump", f"the lid height jumped from {ref * 1e3:.3f} mm to "
                                f"{mean * 1e3:.3f} mm (limit {jump * 1e3:g} mm): the lid was "
                                "touched or the packing collapsed", mean - ref)
        self._lid_ref = mean

    def accel_in_band(self, rms: float, *, full_drive: bool, recovering: bool = False) -> bool:
        band = self.limits.accel_band
        if band is None or not full_drive:
            return True
        lo, hi = band
        if recovering:
            # The band narrowed by the hysteresis; a band open on one side (only min:
            # or only max:) is narrowed by that fraction of its one bound.
            width = hi - lo if math.isfinite(hi) and lo > 0 else (
                hi if math.isfinite(hi) else lo)
            margin = self.limits.hysteresis * width
            lo = lo + margin if lo > 0 else lo
            hi = hi - margin if math.isfinite(hi) else hi
        return lo <= rms <= hi

    def check_accel(self, rms: float, *, full_drive: bool) -> None:
        if not self.accel_in_band(rms, full_drive=full_drive):
            lo, hi = self.limits.accel_band  # type: ignore[misc]
            g = STANDARD_GRAVITY
            band = (f"{lo / g:.3f}..{hi / g:.3f} g" if math.isfinite(hi) and lo > 0 else
                    f"above {lo / g:.3f} g" if lo > 0 else f"below {hi / g:.3f} g")
            raise InterlockTrip("accel_out_of_band", f"the accelerometer reads "
                                f"{rms / g:.3f} g rms at full drive, not {band}: check the "
                                "piezos, their amplifier and the sensor", rms)
