"""From a protocol's vibration ("100 %", "3 Vpp", "0.2 g") to the generator's amplitude.

A level in g is reached through a calibration of accelerometer rms against drive
amplitude, measured once per run on the rig itself and recorded.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from rig.engine.events import Events
from rig.errors import ConfigError
from rig.vocabulary.values import G, Vibration

if TYPE_CHECKING:
    from drivers.roles import DriveSettings, VibrationSource

    #: A read-back, or None from a generator that gives none (a stand-in).
    Readback = TypeVar("Readback", DriveSettings, DriveSettings | None)
else:
    Readback = TypeVar("Readback")

CALIBRATION_FRACTIONS = (0.1, 0.25, 0.5, 0.75, 1.0)
CALIBRATION_SNAPSHOT_S = 1.0


class DriveResolver:
    """Holds the drive now and turns vibration levels into generator commands."""

    def __init__(self, generator: VibrationSource, max_drive_vpp: float, frequency_hz: float,
                 events: Events) -> None:
        self.generator = generator
        self.max_vpp = float(max_drive_vpp)
        self.default_frequency = float(frequency_hz)
        self.events = events
        self.vpp = 0.0
        self.frequency_hz = self.default_frequency
        self.calibration: tuple[np.ndarray, np.ndarray] | None = None  # (vpp, rms m/s^2)
        #: The generator's last read-back (DriveSettings) and its wall time: what the
        #: instrument said, for the record and for a safe state it cannot confirm.
        self.readback: DriveSettings | None = None
        self.readback_wall: float | None = None

    @property
    def full(self) -> bool:
        """Driven at the rig's maximal level (where the accelerometer band applies)."""
        return self.vpp >= self.max_vpp * (1 - 1e-6)

    def describe(self) -> str:
        if self.vpp <= 0:
            return "off"
        return (f"{self.vpp:.4g} Vpp ({self.vpp / self.max_vpp:.0%} of the maximum) at "
                f"{self.frequency_hz:g} Hz")

    def amplitude(self, vibration: Vibration | None, measure: Callable[[float], float]) -> float:
        if vibration is None:
            return 0.0
        kind, value = vibration.kind, float(vibration.value)
        if kind == "fraction":
            return value * self.max_vpp
        if kind == "volts":
            return value
        if kind == "rms":
            return self._vpp_for_rms(value, measure)
        raise ConfigError(f"unknown vibration kind {kind!r}")

    def apply(self, vibration: Vibration | None, frequency_hz: float | None,
              measure: Callable[[float], float]) -> DriveSettings | None:
        """Drive at ``vibration`` (None or 0: outputs off); the generator's read-back of
        the change (also kept in ``readback``), or None when nothing changed."""
        vpp = self.amplitude(vibration, measure)
        freq = self.default_frequency if frequency_hz is None else float(frequency_hz)
        if vpp <= 0:
            if self.vpp > 0 or self.readback is None:
                self.note_readback(self.generator.output(False))
            self.vpp = 0.0
            return self.readback
        settings = None
        if abs(vpp - self.vpp) > 1e-9 or freq != self.frequency_hz or self.vpp <= 0:
            settings = self.note_readback(self.generator.set_drive(vpp, freq))
            if self.vpp <= 0:
                settings = self.note_readback(self.generator.output(True))
        self.vpp, self.frequency_hz = vpp, freq
        return settings

    def off(self) -> DriveSettings:
        """Outputs off, confirmed by the generator's read-back (returned)."""
        settings = self.note_readback(self.generator.output(False))
        self.vpp = 0.0
        return settings

    def restore(self, vpp: float, frequency_hz: float) -> DriveSettings:
        """Back to ``vpp`` at ``frequency_hz`` (after an operator step, or on resume)."""
        self.note_readback(self.generator.set_drive(vpp, frequency_hz))
        settings = self.note_readback(self.generator.output(True))
        self.vpp, self.frequency_hz = float(vpp), float(frequency_hz)
        return settings

    def note_readback(self, settings: Readback) -> Readback:
        """Keep ``settings`` (a read-back) as what the generator last said; returned."""
        if settings is not None:
            self.readback = settings
            self.readback_wall = time.time()
        return settings

    def forget(self) -> None:
        """After a safe state the outputs are off, whatever was set before."""
        self.vpp = 0.0

    def _vpp_for_rms(self, target: float, measure: Callable[[float], float]) -> float:
        if self.calibration is None:
            self.calibration = self._calibrate(measure)
        vpps, rms = self.calibration
        if not rms[0] <= target <= rms[-1]:
            raise ConfigError(f"a vibration of {target / G:.3g} g rms is outside what "
                              f"the rig reaches ({rms[0] / G:.3g} .. "
                              f"{rms[-1] / G:.3g} g at {vpps[0]:.3g} .. "
                              f"{vpps[-1]:.3g} Vpp)")
        return float(np.interp(target, rms, vpps))

    def _calibrate(self, measure: Callable[[float], float]) -> tuple[np.ndarray, np.ndarray]:
        """Accelerometer rms at a few drive levels, at the rig's drive frequency."""
        vpps, rms = [], []
        for fraction in CALIBRATION_FRACTIONS:
            vpp = fraction * self.max_vpp
            self.note_readback(self.generator.set_drive(vpp, self.default_frequency))
            if self.vpp <= 0:
                self.note_readback(self.generator.output(True))
                self.vpp = vpp
            self.vpp, self.frequency_hz = vpp, self.default_frequency
            vpps.append(vpp)
            rms.append(measure(CALIBRATION_SNAPSHOT_S))
        v, r = np.asarray(vpps), np.asarray(rms)
        if np.any(np.diff(r) <= 0):
            raise ConfigError("the accelerometer rms does not grow with the drive "
                              f"({', '.join(f'{x:.3g}' for x in r)} m/s^2 at "
                              f"{', '.join(f'{x:.3g}' for x in v)} Vpp): a level in g cannot "
                              "be reached; check the accelerometer and the piezos")
        # one event datum per level (JSON numbers; Any: none of them is t_s or unit_id)
        levels: dict[str, Any] = {f"rms_at_{x:.4g}_vpp": float(y)
                                  for x, y in zip(v, r, strict=True)}
        self.events("calibration", "accelerometer rms against drive measured", **levels)
        return v, r
