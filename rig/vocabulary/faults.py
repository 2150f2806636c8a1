"""Faults, the one room: every fault condition of the rig (one class each), the actions,
the protocol's policy and interlock settings.

A condition says what trips it (a reading past a limit, or an exception a driver
raises), when it clears, how long it must stay clear before the unit starts again, and
the action taken when the protocol's ``on_fault`` does not name it. The protocol parser
takes its ``on_fault`` keys from here, the engine its checks and the exception -> kind
mapping, and docs/protocols.md its table (``python -m rig.vocabulary.faults`` prints
it; a test keeps the two equal). In the manner of Bluesky's suspenders, the conditions that watch a
signal (`Tension`, `LidJump`, `VibrationBand`) are small objects holding their limit.

Several conditions may share a kind (the ``on_fault`` key): a tension above (M2 - M1) g
and a probe at its range are both ``overload``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np

from rig.errors import (
    DaqError,
    DiskFull,
    ForceOverload,
    InstrumentError,
    LinkDown,
    RigError,
    StageError,
)
from rig.vocabulary.values import G as STANDARD_GRAVITY

FaultAction = Literal["suspend", "skip_unit", "abort", "retry"]
FAULT_ACTIONS: tuple[FaultAction, ...] = ("suspend", "skip_unit", "abort", "retry")
#: The action of a kind the protocol does not name, unless its ``default:`` says another.
DEFAULT_ACTION: FaultAction = "abort"


#: How the conditions that are not re-read clear: the rig waits safe, then the unit
#: starts again from its beginning.
SETTLE = "after interlocks.settle with the rig safe; the unit starts again from its start"


class InterlockTrip(RigError):
    """A sensor reading left its allowed range; ``kind`` names the fault policy to apply."""

    def __init__(self, kind: str, message: str, value: float | None = None) -> None:
        super().__init__(message)
        self.kind = kind
        self.value = value


class Condition:
    """One fault condition. Class attributes describe it; subclasses that watch a
    reading add a ``check`` that raises `InterlockTrip`."""

    kind: ClassVar[str]  # the on_fault key
    title: ClassVar[str]
    trips: ClassVar[str]  # when it trips (for people)
    clears: ClassVar[str]  # when it clears, and how long it must stay clear
    #: Exceptions of the drivers or the storage that are this condition.
    raised_as: ClassVar[tuple[type[BaseException], ...]] = ()
    #: False: the protocol cannot choose the action (``fixed_action`` always applies).
    configurable: ClassVar[bool] = True
    fixed_action: ClassVar[FaultAction | None] = None
    #: Clear as soon as the condition is gone (True), or only after the protocol's
    #: ``interlocks.settle`` of clear readings.
    clears_at_once: ClassVar[bool] = False
    #: An instrument may not be as the engine left it: the safe state is confirmed
    #: (and recorded) instrument by instrument before anything else.
    doubts_instruments: ClassVar[bool] = False

    @classmethod
    def clear_for_s(cls, settle_s: float) -> float:
        """How long the condition must stay clear before the unit starts again."""
        return 0.0 if cls.clears_at_once else settle_s


class LostLink(Condition):
    kind = "link_lost"
    title = "lost link"
    trips = "an instrument (generator, stage or DAQ) does not answer, even after a reconnect"
    clears = "when every instrument answers again (the generator reprogrammed, outputs off; " \
             "the stage read; the DAQ started and stopped), at once"
    raised_as = (LinkDown,)
    clears_at_once = True
    doubts_instruments = True


class Tension(Condition):
    """The drag above (M2 - M1) g lifts M2 off the probe: the reading is lost."""

    kind = "overload"
    title = "tension"
    trips = "the force exceeds the tension limit (M2 - M1) g of the cell, in any phase"
    clears = SETTLE

    def __init__(self, limit_n: float | None) -> None:
        self.limit_n = limit_n

    def check(self, force: np.ndarray | None) -> None:
        lim = self.limit_n
        if lim is None or force is None or force.size == 0:
            return
        peak = float(np.max(np.abs(force)))
        if peak > lim:
            raise InterlockTrip(self.kind, f"the drag reached {peak:.4g} N, above the "
                                f"tension limit (M2 - M1) g = {lim:.4g} N: M2 would lift "
                                "off the probe; the stage was stopped", peak)


class ProbeRange(Condition):
    kind = "overload"
    title = "probe range"
    trips = "the force probe reads at its range (the DAQ reports it), in any phase"
    clears = SETTLE
    raised_as = (ForceOverload,)


class StageWarning(Condition):
    kind = "stage_fault"
    title = "stage warning"
    trips = "the stage stalled, hit a limit, lost its home or its driver was disabled"
    clears = SETTLE
    raised_as = (StageError,)
    doubts_instruments = True


class LidJump(Condition):
    """A step of the lid height between consecutive readings: the lid was touched or the
    packing collapsed. Holds the last reading as its reference."""

    kind = "lid_jump"
    title = "lid jump"
    trips = "the lid height moves more than interlocks.lid_jump between consecutive " \
            "readings (in every phase, across phases and units)"
    clears = "after interlocks.settle of clear readings (its reference starts again)"

    def __init__(self, jump_m: float | None) -> None:
        self.jump_m = jump_m
        self._ref: float | None = None

    def reset(self) -> None:
        self._ref = None

    def check(self, lid: np.ndarray | None) -> None:
        jump = self.jump_m
        if jump is None or lid is None or lid.size == 0:
            return
        mean = float(np.mean(lid))
        if self._ref is not None and abs(mean - self._ref) > jump:
            ref, self._ref = self._ref, None
            raise InterlockTrip(self.kind, f"the lid height jumped from {ref * 1e3:.3f} mm "
                                f"to {mean * 1e3:.3f} mm (limit {jump * 1e3:g} mm): the lid "
                                "was touched or the packing collapsed", mean - ref)
        self._ref = mean


class VibrationBand(Condition):
    """The accelerometer rms at full drive outside ``interlocks.accel_rms``; recovery is
    inside the band narrowed by the hysteresis (a band open on one side, by that
    fraction of its one bound), so a reading on the edge does not trip and recover over
    and over."""

    kind = "accel_out_of_band"
    title = "vibration band"
    trips = "the accelerometer rms at full drive leaves interlocks.accel_rms (min:, max:)"
    clears = "when back inside the band narrowed by interlocks.hysteresis for " \
             "interlocks.settle"

    def __init__(self, band: tuple[float, float] | None, hysteresis: float = 0.1) -> None:
        self.band = band
        self.hysteresis = hysteresis

    def in_band(self, rms: float, *, full_drive: bool, recovering: bool = False) -> bool:
        band = self.band
        if band is None or not full_drive:
            return True
        lo, hi = band
        if recovering:
            width = hi - lo if math.isfinite(hi) and lo > 0 else (
                hi if math.isfinite(hi) else lo)
            margin = self.hysteresis * width
            lo = lo + margin if lo > 0 else lo
            hi = hi - margin if math.isfinite(hi) else hi
        return lo <= rms <= hi

    def check(self, rms: float, *, full_drive: bool) -> None:
        if self.band is None or self.in_band(rms, full_drive=full_drive):
            return
        lo, hi = self.band
        g = STANDARD_GRAVITY
        band = (f"{lo / g:.3f}..{hi / g:.3f} g" if math.isfinite(hi) and lo > 0 else
                f"above {lo / g:.3f} g" if lo > 0 else f"below {hi / g:.3f} g")
        raise InterlockTrip(self.kind, f"the accelerometer reads {rms / g:.3f} g rms at "
                            f"full drive, not {band}: check the piezos, their amplifier "
                            "and the sensor", rms)


class DaqFault(Condition):
    kind = "daq_fault"
    title = "DAQ fault"
    trips = "the DAQ refuses or fails a task (buffer overflow, time-out, channel error)"
    clears = SETTLE
    raised_as = (DaqError,)
    configurable = False  # under ``default:`` (not a key of its own)
    doubts_instruments = True


class InstrumentFault(Condition):
    kind = "instrument_fault"
    title = "instrument fault"
    trips = "an instrument refuses a command or reports an error"
    clears = SETTLE
    raised_as = (InstrumentError,)
    configurable = False
    doubts_instruments = True


class Disk(Condition):
    kind = "disk_full"
    title = "disk"
    trips = "the run file's disk is full (the writer's reserve is spent)"
    clears = "never within the run: nothing more can be recorded"
    raised_as = (DiskFull,)
    configurable = False
    fixed_action = "abort"
    doubts_instruments = True


#: Every condition, in the documented order, which is also the order exceptions are
#: matched in: each class's exceptions come before the more general ones below it
#: (a ForceOverload is a DaqError, a LinkDown an InstrumentError).
CONDITIONS: tuple[type[Condition], ...] = (
    LostLink, Tension, ProbeRange, StageWarning, VibrationBand, LidJump,
    DaqFault, InstrumentFault, Disk,
)

#: The kinds a protocol's ``on_fault`` may name (the parser's vocabulary).
FAULT_KINDS: tuple[str, ...] = tuple(dict.fromkeys(c.kind for c in CONDITIONS
                                                   if c.configurable))


def conditions_of(kind: str) -> tuple[type[Condition], ...]:
    return tuple(c for c in CONDITIONS if c.kind == kind)


def kind_of(exc: BaseException) -> str:
    """The fault kind of an exception; ``error`` for one no condition names (a bug)."""
    if isinstance(exc, InterlockTrip):
        return exc.kind
    for cond in CONDITIONS:
        if cond.raised_as and isinstance(exc, cond.raised_as):
            return cond.kind
    return "error"


def fixed_action(kind: str) -> FaultAction | None:
    """The action no protocol can change for ``kind`` (a full disk aborts), or None."""
    for cond in conditions_of(kind):
        if cond.fixed_action is not None:
            return cond.fixed_action
    return None


def clears_at_once(kind: str) -> bool:
    """Recovered as soon as the condition is gone (no settle time)."""
    return any(c.clears_at_once for c in conditions_of(kind))


def doubts_instruments(kind: str) -> bool:
    """After this kind, confirm each instrument's safe state (it may not be as left)."""
    return any(c.doubts_instruments for c in conditions_of(kind))


def markdown_table() -> str:
    """The table of docs/protocols.md (between its ``faults-table`` markers)."""
    rows = ["| condition | `on_fault` key | trips when | clears | action if not named |",
            "|---|---|---|---|---|"]
    for c in CONDITIONS:
        key = f"`{c.kind}`" if c.configurable else f"`{c.kind}` (not settable)"
        action = (f"`{c.fixed_action}`, always" if c.fixed_action else
                  f"the policy's `default` (`{DEFAULT_ACTION}`)")
        rows.append(f"| {c.title} | {key} | {c.trips} | {c.clears} | {action} |")
    return "\n".join(rows) + "\n"


# ---- what a protocol sets -------------------------------------------------------------
@dataclass(frozen=True)
class FaultPolicy:
    by_kind: Mapping[str, FaultAction]
    default: FaultAction = DEFAULT_ACTION
    max_retries: int = 1  # "retry" re-runs the unit this many times, then skips it

    def action(self, kind: str) -> FaultAction:
        return self.by_kind.get(kind, self.default)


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


if __name__ == "__main__":
    sys.stdout.write(markdown_table())
