"""What steps ask the engine to do. Plans say what; the engine decides how (principle 1).

A step kind's generator (``rig.steps``) yields these commands and receives each one's
result (named in each command's docstring); only the engine (``rig.engine.executor``,
one ``_do_<command>`` each) touches instruments, waits, checks interlocks and records.
A step kind that needs something no command here does is a new engine capability: a
command here and its handler in the executor.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from rig.vocabulary.values import Intruder, Plateau, Record, Vibration


@dataclass(frozen=True)
class SetDrive:
    """Vibrate at ``vibration`` (None or 0: outputs off) at ``frequency_hz`` (None: the
    rig's); returns the generator's read-back of the change, or None."""

    vibration: Vibration | None
    frequency_hz: float | None = None


@dataclass(frozen=True)
class Acquire:
    """Let ``duration_s`` of DAQ time pass, recording by ``record``; returns seconds spent.

    ``plateau``: stop early once the lid height has settled (returns earlier).
    """

    name: str
    duration_s: float
    record: Mapping[str, Record] = field(default_factory=dict)
    plateau: Plateau | None = None


@dataclass(frozen=True)
class Tare:
    """Zero the force at rest, averaged over ``duration_s``; returns the tare [N]."""

    duration_s: float


@dataclass(frozen=True)
class Home:
    """Move the stage to its reference position; returns None."""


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
    record: Mapping[str, Record] = field(default_factory=dict)
    intruder: Intruder | None = None


@dataclass(frozen=True)
class DragResult:
    commanded_velocity_m_s: float
    start_m: float
    end_m: float
    duration_s: float


@dataclass(frozen=True)
class MoveTo:
    """Move the stage back to ``position_m`` (a relative move); returns where it is [m]."""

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
    """Ask a person ``message``, the stage stopped and the drive off; returns None once
    confirmed."""

    message: str


@dataclass(frozen=True)
class Mount:
    """The step needs ``intruder`` on the wire (the engine asks whoever can change it);
    returns None."""

    intruder: Intruder


Command = (SetDrive | Acquire | Tare | Home | Position | Drag | MoveTo | MeasureAccel
           | AskOperator | Mount)
