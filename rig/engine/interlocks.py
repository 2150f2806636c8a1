"""Interlocks: conditions on what the sensors read that stop a unit (principle 5).

The conditions themselves (what trips, what clears, their messages) are `rig.vocabulary.faults`'s;
here they are armed with the limits of one run. A trip is an `InterlockTrip` carrying its
fault kind; the engine applies the protocol's policy for that kind (suspend, skip the
unit, retry, abort) and records it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.vocabulary.faults import InterlockTrip, LidJump, Tension, VibrationBand

__all__ = ["InterlockTrip", "Interlocks", "Limits"]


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
        self.tension = Tension(limits.force_limit_n)
        self.lid = LidJump(limits.lid_jump_m)
        self.vibration = VibrationBand(limits.accel_band, limits.hysteresis)

    def reset_lid(self) -> None:
        """Forget the last lid height (a new acquisition, e.g. after a pull moved it)."""
        self.lid.reset()

    def check_force(self, force: np.ndarray | None) -> None:
        self.tension.check(force)

    def check_lid(self, lid: np.ndarray | None) -> None:
        self.lid.check(lid)

    def accel_in_band(self, rms: float, *, full_drive: bool, recovering: bool = False) -> bool:
        return self.vibration.in_band(rms, full_drive=full_drive, recovering=recovering)

    def check_accel(self, rms: float, *, full_drive: bool) -> None:
        self.vibration.check(rms, full_drive=full_drive)
