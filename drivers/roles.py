"""The instrument roles: what the engine asks of a vibration source, a translation stage
and a DAQ, whatever instrument plays the part, and the values they exchange.

Each role is a `typing.Protocol`: a driver fills a role by having its methods, not by
inheriting from anything. `missing(driver, role)` names what a
driver lacks; the registry (`drivers.registry`) checks every driver against its role
when a rig is opened, so a model that does not fit is a ConfigError naming the rig file
and the model, before anything moves.

Every role has the same `safe_state()`: it never raises, returns within about a second
with its instrument gone, and says what the instrument itself confirmed in one
`SafeReport`.

SI units throughout: volts at the load, hertz, metres, m/s, newtons, seconds.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from scipy.constants import g as scipy_g

STANDARD_GRAVITY = scipy_g  # m/s^2 per g (scipy.constants)


# ---- the safe state, one answer for every role ----------------------------------------
@dataclass(frozen=True)
class SafeReport:
    """One instrument's answer to "be safe": what it confirmed, or why it could not.

    ``instrument`` names the role it plays ("generator", "stage", "daq"; the engine
    renames a second DAQ "snapshot daq"); ``detail`` is what it confirmed (e.g.
    "outputs off (read back)") or why not, in words for the operator.

    A report has no truth value (``if gen.safe_state():`` is a TypeError): read
    ``confirmed``, so that "it answered" is never taken for "it is safe".
    """

    instrument: str
    confirmed: bool
    detail: str

    def line(self) -> str:
        state = "safe (confirmed)" if self.confirmed else "NOT confirmed safe"
        return f"{self.instrument}: {state}: {self.detail}"

    def __bool__(self) -> bool:
        raise TypeError("a SafeReport has no truth value: read .confirmed")


# ---- the vibration source (the piezo drive) -------------------------------------------
@dataclass(frozen=True)
class Identity:
    vendor: str
    model: str
    serial: str
    firmware: str


@dataclass(frozen=True)
class ChannelSettings:
    """One output as read back from the instrument (SI units, volts at the load).

    ``limit_low`` / ``limit_high`` are the voltage limits the instrument enforces: its
    programmed limits where it has them (``limit_on`` True), else the output's own
    range at this load (``limit_on`` False).
    """

    channel: int
    function: str  # the instrument's own name of the waveform ("SQU", "SQUARE")
    frequency: float  # Hz
    amplitude_vpp: float  # V
    offset: float  # V
    duty_cycle: float  # percent
    phase_deg: float
    polarity_inverted: bool
    output_on: bool
    load: float  # ohm, math.inf for a high-impedance load
    limit_low: float  # V
    limit_high: float  # V
    limit_on: bool


@dataclass(frozen=True)
class DriveSettings:
    """Every driven channel, read back after the last change."""

    channels: tuple[ChannelSettings, ...]

    @property
    def frequency(self) -> float:
        return self.channels[0].frequency

    @property
    def amplitude_vpp(self) -> float:
        return self.channels[0].amplitude_vpp

    @property
    def output_on(self) -> bool:
        return all(c.output_on for c in self.channels)


@runtime_checkable
class VibrationSource(Protocol):
    """The piezo drive as the engine sees it: neighbouring piezos in antiphase, a square
    wave of one amplitude and frequency on every driven channel. Every change is
    verified by reading it back; a value the instrument changed or refused raises
    (`rig.errors.InstrumentRefused`), a dead link `LinkDown`."""

    def configure(self) -> DriveSettings:
        """Program the waveform, limits and antiphase; outputs stay off."""
        ...

    def set_drive(self, amplitude_vpp: float, frequency: float | None = None) -> DriveSettings:
        """Change amplitude [Vpp at the load] and optionally frequency [Hz], verified."""
        ...

    def output(self, on: bool) -> DriveSettings:
        """Switch every driven output on or off, verified."""
        ...

    def safe_state(self) -> SafeReport:
        """Every output off, read back; never raises."""
        ...

    def identity(self) -> Identity:
        ...

    def outputs(self) -> tuple[tuple[bool, float], ...]:
        """(output on, amplitude Vpp) of each driven channel, read now, as cheaply as
        the instrument allows (the question a run asks often)."""
        ...

    def settings(self) -> DriveSettings:
        """Read every setting back from the instrument."""
        ...

    def close(self) -> None:
        """Release the link (the outputs stay as they are)."""
        ...


# ---- the translation stage --------------------------------------------------------------
@runtime_checkable
class TranslationStage(Protocol):
    """What the engine needs of a stage; positions in m, velocities in m/s. Warnings of
    the device (stall, limit, driver disabled) raise the typed `rig.errors.StageError`s."""

    def open(self) -> None:
        """Connect now (otherwise the first command does)."""
        ...

    def home(self) -> None: ...
    def move_velocity(self, v_m_s: float) -> float: ...
    def move_to(self, position_m: float) -> float: ...

    def move_by(self, distance_m: float, v_m_s: float) -> float:
        """A pull of known length at V: the stage stops itself at the distance; the
        velocity actually commanded is returned."""
        ...

    def stop(self) -> None: ...
    def estop(self) -> None: ...
    def position(self) -> float: ...
    def is_busy(self) -> bool: ...
    def limits(self) -> tuple[float, float]: ...
    def check(self) -> frozenset[str]: ...

    def safe_state(self) -> SafeReport:
        """Stop, acknowledged by the stage; never raises."""
        ...

    def identity(self) -> Any:
        """A dataclass of what the device says it is (recorded in the run file)."""
        ...

    def close(self) -> None: ...


# ---- the DAQ ------------------------------------------------------------------------------
def rms(values: np.ndarray) -> float:
    """Root mean square of a block (0 for an empty one)."""
    v = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(v * v))) if v.size else 0.0


@dataclass(frozen=True)
class Acceleration:
    """One block of accelerometer samples in m/s^2."""

    values: np.ndarray  # m/s^2

    @property
    def g(self) -> np.ndarray:
        return self.values / STANDARD_GRAVITY

    @property
    def rms(self) -> float:
        """Root mean square over the block, m/s^2."""
        return rms(self.values)

    @property
    def rms_g(self) -> float:
        return self.rms / STANDARD_GRAVITY


@dataclass(frozen=True)
class Block:
    """Calibrated samples of one read, per sensor; a sensor not configured is None.

    Each sensor's arrays cover the same stretch of time at its own rate: from `start_s`
    (seconds since the acquisition started) for `duration_s`. A *watched* sensor (a
    monitor: started with ``watch=``) is in `watch` instead: only its most recent
    samples, at most `WATCH_S` of them, ending at the block's end.
    """

    start_s: float
    duration_s: float
    rates: Mapping[str, float]  # actual S/s per sensor role
    force: np.ndarray | None = None  # N, tare subtracted
    lid: np.ndarray | None = None  # m
    accel: Acceleration | None = None
    watch: Mapping[str, np.ndarray] = field(default_factory=dict)  # role -> latest samples

    def watch_start_s(self, role: str) -> float:
        """Time of the first of the watched samples of ``role``."""
        return self.start_s + self.duration_s - self.watch[role].size / self.rates[role]


#: A watched sensor is read for at most its most recent this many seconds per block:
#: every sample where blocks last half a second (the rig), one second of each block
#: where they last a minute (the simulated rig, which then computes only that second).
WATCH_S = 1.0


class SafeState(Protocol):
    def safe_state(self) -> SafeReport:
        """Stop acquiring and release every task; confirmed, or why not. Never raises
        (called on every exit path)."""
        ...


class BlockSource(Protocol):
    """A hardware-timed source of calibrated blocks, the clock of the run."""

    def start(self, rates: Mapping[str, float] | None = None, *,
              roles: Iterable[str] | None = None,
              watch: Iterable[str] = ()) -> Mapping[str, float]:
        """Start acquiring `roles` ("force", "lid", "accel"; default all configured) at
        the requested S/s per role, paced by the first; returns their actual rates.
        `watch`: roles read as monitors (their most recent samples only; not the pacer)."""
        ...

    def read_block(self, n: int, *, watched: bool = True) -> Block:
        """The next n samples of the pacing sensor and the same time span of the others
        (``watched=False``: the watched sensors are not read this time)."""
        ...

    @property
    def actual_rate(self) -> float:
        """Actual S/s of the pacing sensor (the first of the roles started)."""
        ...

    def stop(self) -> None:
        """Stop acquiring; a later start of the same roles and rates reuses the tasks."""
        ...

    def close(self) -> None:
        """Stop and release every task and the link."""
        ...


class Tareable(Protocol):
    #: The offset subtracted from every force reading [N]: set by `tare`, and restored
    #: by the engine when a run resumes (the tare outlives the process that took it).
    tare_n: float

    def tare(self, n: int) -> float:
        """Average n force samples, subtract that from now on; returns the tare in N."""
        ...


class Daq(BlockSource, Tareable, SafeState, Protocol):
    """Everything the engine asks of the rig's DAQ: force, lid and accelerometer.

    Not runtime checkable: on Python 3.11 ``isinstance`` would read ``actual_rate``,
    which a DAQ not yet started refuses; `missing` looks members up without running
    them."""


#: The role each rig config section's instrument plays.
ROLES: Mapping[str, type] = {"generator": VibrationSource, "stage": TranslationStage,
                             "daq": Daq}


def members(role: type) -> tuple[str, ...]:
    """The methods, properties and attributes ``role`` (a Protocol) asks for, sorted."""
    names: set[str] = set()
    for cls in inspect.getmro(role):
        if cls in (object, Protocol) or not getattr(cls, "_is_protocol", False):
            continue
        names.update(n for n in vars(cls) if not n.startswith("_"))
        names.update(n for n in getattr(cls, "__annotations__", {}) if not n.startswith("_"))
    return tuple(sorted(names))


def missing(obj: object, role: type) -> list[str]:
    """What ``obj`` lacks to play ``role``: every member it does not have (or has but
    cannot call, where the role asks for a method). Empty: it fills the role."""
    out = []
    absent = object()
    for name in members(role):
        # Looked up without running it: a property of a driver not yet started may raise.
        have = inspect.getattr_static(obj, name, absent)
        if have is absent:
            out.append(name)
            continue
        wanted = inspect.getattr_static(role, name, None)
        if inspect.isfunction(wanted) and not callable(have):
            out.append(name)
    return out
