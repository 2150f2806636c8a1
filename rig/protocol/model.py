"""What a protocol is once it is read: frozen dataclasses in SI units.

These are the engine's input. Parsing (``parse``), expansion into units (``expand``),
estimates (``estimate``) and the checks against a rig (``check``) live elsewhere.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rig.errors import ConfigError

CHANNELS = ("force", "lid", "accel")
FAULT_KINDS = ("link_lost", "overload", "stage_fault", "accel_out_of_band", "lid_jump")
FAULT_ACTIONS = ("suspend", "skip_unit", "abort", "retry")
ORDERS = ("sequential", "shuffled", "interleaved")

VibrationKind = Literal["fraction", "volts", "rms"]
RecordMode = Literal["off", "raw", "auto", "decimate", "stats", "snapshot"]
FaultAction = Literal["suspend", "skip_unit", "abort", "retry"]


class ProtocolError(ConfigError):
    """A protocol is invalid. ``problems`` holds every problem found, each
    ``file:line key: message``; the message of the exception is all of them, one a line."""

    def __init__(self, problems: list[str], total: int | None = None) -> None:
        super().__init__("\n".join(problems))
        self.problems = list(problems)
        self.total = len(self.problems) if total is None else total  # beyond those listed


@dataclass(frozen=True)
class Vibration:
    """A drive level: ``fraction`` of the rig's max_drive_vpp (0..1), ``volts`` peak to
    peak at the generator, or ``rms``, a target rms acceleration in m/s^2 that the engine
    reaches by a calibration against the accelerometer."""

    kind: VibrationKind
    value: float

    @property
    def is_off(self) -> bool:
        return self.value == 0.0


OFF = Vibration("fraction", 0.0)


@dataclass(frozen=True)
class Record:
    """How one channel is stored during one step (see docs/protocols.md)."""

    mode: RecordMode
    rate_hz: float | None = None  # raw: acquired rate (None: the hardware rate); decimate
    interval_s: float | None = None  # stats: one row per interval; snapshot: period
    length_s: float | None = None  # snapshot: length of each snapshot


RECORD_OFF = Record("off")


@dataclass(frozen=True)
class Plateau:
    """Stop a preparation early once the lid height moved less than ``tolerance_m`` over
    the last ``window_s``."""

    window_s: float
    tolerance_m: float


@dataclass(frozen=True)
class Intruder:
    """What is dragged: ``wire`` alone, or ``bead`` (a bead of ``bead_diameter_m`` glued
    on the wire)."""

    name: Literal["wire", "bead"]
    bead_diameter_m: float | None = None


WIRE = Intruder("wire")


@dataclass(frozen=True)
class Prepare:
    vibration: Vibration
    duration_s: float
    plateau: Plateau | None
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None


@dataclass(frozen=True)
class Tare:
    duration_s: float = 1.0
    where: str = ""
    name: str | None = None


@dataclass(frozen=True)
class Pull:
    intruder: Intruder
    velocity_m_s: float
    distance_m: float | None  # exactly one of distance_m and duration_s is set
    duration_s: float | None
    vibration: Vibration
    return_to_start: bool
    settle_s: float
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None

    @property
    def travel_m(self) -> float:
        """Distance travelled by the pull itself (before any return)."""
        if self.distance_m is not None:
            return self.distance_m
        return self.velocity_m_s * (self.duration_s or 0.0)


@dataclass(frozen=True)
class FrequencyResponse:
    frequencies_hz: tuple[float, ...]
    vibration: Vibration
    dwell_s: float
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None


@dataclass(frozen=True)
class Wait:
    duration_s: float
    vibration: Vibration | None  # None: the drive is off
    where: str = ""
    record: Mapping[str, Record] = field(default_factory=dict)
    name: str | None = None


@dataclass(frozen=True)
class Home:
    where: str = ""
    name: str | None = None


@dataclass(frozen=True)
class Operator:
    message: str
    where: str = ""
    name: str | None = None


Step = Prepare | Tare | Pull | FrequencyResponse | Wait | Home | Operator


@dataclass(frozen=True)
class Unit:
    """A unit of work: the engine pauses, resumes, skips and journals whole units."""

    id: str  # stable for the same protocol text: "u0007-s1-wire-v3p3ums-vib100pct-r2"
    index: int  # position in execution order
    label: str  # "pull wire V=3.3 um/s vib=100 % repeat 2/5"
    params: Mapping[str, float | str | int]
    steps: tuple[Step, ...]
    estimated_s: float
    estimated_bytes: int = 0


@dataclass(frozen=True)
class FaultPolicy:
    by_kind: Mapping[str, FaultAction]
    default: FaultAction = "abort"
    max_retries: int = 1  # "retry" re-runs the unit this many times, then skips it

    def action(self, kind: str) -> FaultAction:
        return self.by_kind.get(kind, self.default)


@dataclass(frozen=True)
class ResumePolicy:
    reprepare_after_idle_s: float | None = None  # None: never re-prepare on resume
    prepare_unit: str | None = None  # id of the unit whose prepare step is re-run
    prepare: Prepare | None = None  # the step re-run before the first unit not done
    #: After a crash of the daemon: "resume" the run by itself, or "wait" for an operator
    #: (None: the daemon's rule, unattended runs resume and attended ones wait).
    after_crash: str | None = None


@dataclass(frozen=True)
class Interlocks:
    """Conditions that trip a fault (kinds accel_out_of_band, lid_jump). A tripped
    condition clears once back inside its limit narrowed by ``hysteresis`` (a fraction)
    for ``settle_s``."""

    accel_rms_min_m_s2: float | None = None  # checked while the drive is on
    accel_rms_max_m_s2: float | None = None
    lid_jump_m: float | None = None  # a lid step larger than this within one block
    settle_s: float = 10.0
    hysteresis: float = 0.1


@dataclass(frozen=True)
class Plan:
    name: str
    path: Path
    text: str
    sha256: str
    rig_path: Path | None
    units: tuple[Unit, ...]
    seed: int | None
    order: str  # the sweeps' orders, comma separated, in the order they are written
    on_fault: FaultPolicy
    resume: ResumePolicy
    attended: bool
    interlocks: Interlocks
    estimated_s: float
    estimated_bytes: int
    warnings: tuple[str, ...] = ()
