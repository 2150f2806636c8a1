"""What steps ask the engine to do. Plans say what; the engine decides how (principle 1).

A step is a generator that yields these commands and receives each one's result; only
the engine touches instruments, waits, checks interlocks and records.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class SetDrive:
    """Vibrate at ``vibration`` (a protocol `Vibration`; None: outputs off)."""

    vibration: Any
    frequency_hz: float | None = None


@dataclass(frozen=True)
class Acquire:
    """Let ``duration_s`` of DAQ time pass, recording by ``record``; returns seconds spent.

    ``plateau``: stop early once the lid height has settled (returns earlier).
    """

    name: str
    duration_s: float
    record: Mapping[str, Any] = field(default_factory=dict)
    plateau: Any = None


@dataclass(frozen=True)
class Tare:
    duration_s: float


@dataclass(frozen=True)
class Home:
    pass


@dataclass(frozen=True)
class Position:
    """Returns the stage position [m]."""


@dataclass(frozen=True)
class Drag:
    """Move the stage at ``velocity_m_s`` over ``distance_m`` (or for ``duration_s``),
    recording by ``record``; returns the `DragResult`."""

    name: str
    velocity_m_s: float
    distance_m: float | None
    duration_s: float | None
    record: Mapping[str, Any] = field(default_factory=dict)
    intruder: Any = None


@dataclass(frozen=True)
class DragResult:
    commanded_velocity_m_s: float
    start_m: float
    end_m: float
    duration_s: float


@dataclass(frozen=True)
class MoveTo:
    position_m: float


@dataclass(frozen=True)
class MeasureAccel:
    """A snapshot of ``length_s`` of the accelerometer; returns its rms [m/s^2] and
    appends it, with ``row``, to the unit's table ``table``."""

    length_s: float
    table: str
    row: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class AskOperator:
    message: str


@dataclass(frozen=True)
class Mount:
    """The step needs ``intruder`` on the wire (the engine asks whoever can change it)."""

    intruder: Any
