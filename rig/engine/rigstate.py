"""What later units depend on, beyond the protocol: the rig's state between units.

The tare offset, the intruder on the wire, the drive level, the accelerometer
calibration in use and the stage position are set by one unit and used by the next. A
run that is resumed in a new process (after SIGTERM, a crash, a power cut) starts from
this record, so it measures what an uninterrupted run would: it is written to the
journal before every unit (and after each one ends) and to the run file's events.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from rig.vocabulary.values import Intruder


@dataclass(frozen=True)
class Mounted:
    """The intruder on the wire as the engine knows it: ``wire``, or ``bead`` with its
    diameter [m]. Compared with a step's intruder by these two fields."""

    name: str
    bead_diameter_m: float | None = None

    @classmethod
    def of(cls, intruder: Intruder | Mounted | None) -> Mounted | None:
        if intruder is None:
            return None
        d = getattr(intruder, "bead_diameter_m", None)
        return cls(str(getattr(intruder, "name", "wire")), None if d is None else float(d))


@dataclass(frozen=True)
class RigState:
    """The rig between units. None: not known (nothing set it yet)."""

    tare_n: float | None = None  # N, the offset subtracted from the force
    intruder: Mounted | None = None
    drive_vpp: float = 0.0  # as read back from the generator; 0: outputs off
    drive_frequency_hz: float | None = None
    calibration: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # (Vpp, m/s^2)
    stage_m: float | None = None  # m, where the stage last reported it was
    tare_stderr_n: float | None = None  # N, the standard error of the tare in use

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["intruder"] = None if self.intruder is None else asdict(self.intruder)
        out["calibration"] = (None if self.calibration is None
                              else [list(self.calibration[0]), list(self.calibration[1])])
        return out

    @classmethod
    def from_json(cls, data: object) -> RigState:
        """From a journal record's ``state``; raises ValueError / TypeError / KeyError
        when it is not one."""
        if not isinstance(data, dict):
            raise TypeError(f"a rig state is a JSON object, not {type(data).__name__}")
        intr = data.get("intruder")
        cal = data.get("calibration")

        def number(key: str) -> float | None:
            v = data.get(key)
            return None if v is None else float(v)

        return cls(
            tare_n=number("tare_n"),
            intruder=None if intr is None else Mounted(
                str(intr["name"]), None if intr.get("bead_diameter_m") is None
                else float(intr["bead_diameter_m"])),
            drive_vpp=float(data.get("drive_vpp") or 0.0),
            drive_frequency_hz=number("drive_frequency_hz"),
            calibration=None if cal is None else (tuple(float(x) for x in cal[0]),
                                                   tuple(float(x) for x in cal[1])),
            stage_m=number("stage_m"), tare_stderr_n=number("tare_stderr_n"))

    def describe(self) -> str:
        parts = []
        if self.tare_n is not None:
            parts.append(f"tare {self.tare_n:.6g} N")
        if self.intruder is not None:
            d = self.intruder.bead_diameter_m
            parts.append("the wire alone" if not d else f"a {d * 1e3:g} mm bead on the wire")
        parts.append(f"drive {self.drive_vpp:.4g} Vpp" if self.drive_vpp > 0 else "drive off")
        if self.calibration is not None:
            parts.append(f"accelerometer calibration at {len(self.calibration[0])} levels")
        if self.stage_m is not None:
            parts.append(f"stage at {self.stage_m * 1e3:.3f} mm")
        return ", ".join(parts)
