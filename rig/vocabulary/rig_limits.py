"""What the rig allows, as the protocol's checks and the step kinds' estimates need it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rig.config import RigConfig


@dataclass(frozen=True)
class RigLimits:
    """What the rig allows, SI. ``known`` is False when no rig config was given: the
    numbers are then the defaults and only used for estimates."""

    max_drive_vpp: float = 10.0
    max_velocity_m_s: float = 5e-3
    travel_m: float = 0.1
    force_rate_hz: float = 1000.0
    lid_rate_hz: float = 100.0
    accel_rate_hz: float = 25600.0
    known: bool = False

    @classmethod
    def from_rig(cls, rig: RigConfig | None) -> RigLimits:
        if rig is None:
            return cls()
        d = cls()
        gen, stage, daq = rig.generator, rig.stage, rig.daq
        return cls(
            max_drive_vpp=gen.max_drive_vpp if gen else d.max_drive_vpp,
            max_velocity_m_s=stage.max_velocity_m_s if stage else d.max_velocity_m_s,
            travel_m=(stage.travel_max_m - stage.travel_min_m) if stage else d.travel_m,
            force_rate_hz=daq.force.rate_hz if daq and daq.force else d.force_rate_hz,
            lid_rate_hz=daq.lid.rate_hz if daq and daq.lid else d.lid_rate_hz,
            accel_rate_hz=daq.accel.rate_hz if daq and daq.accel else d.accel_rate_hz,
            known=True,
        )

    def rate(self, channel: str) -> float:
        return {"force": self.force_rate_hz, "lid": self.lid_rate_hz,
                "accel": self.accel_rate_hz}[channel]
