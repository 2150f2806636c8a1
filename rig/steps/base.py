"""What a step kind is: one class that says everything about one kind of protocol step.

A kind (``rig/steps/<kind>.py``) holds its typed fields (a frozen dataclass), the keys
its body may have and what it records by default, how it is read from the protocol
(through a `StepReader` the parser hands it, so its problems are ``file:line key:
message`` like every other), its label, how long it takes and how much it stores, its
checks across the steps of a plan, and the commands it asks the engine for. The
registry (`rig.steps.registry`) is what the parser, the expander, the estimator, the
checks and the engine read.

Nothing here imports the protocol parser or the engine: a kind speaks the vocabulary
(`rig.vocabulary`) only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Generator, Hashable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Generic, Protocol, TypeVar

from rig.vocabulary.commands import Command
from rig.vocabulary.plan import Step
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import Intruder, Record, Vibration, resolve_auto

#: A step's commands: a generator that yields engine commands and is sent each one's
#: result (the type each command's docstring names).
StepRun = Generator[Command, Any, None]
#: A path below a step's own, e.g. ("until_plateau", "window").
At = tuple[Hashable, ...]

S = TypeVar("S", bound=Step)

#: What a sweep's ``over`` may vary (the parser reads each); a kind's `sweep_fields` say
#: which of them it takes.
SWEEP_VARIABLES = ("vibration", "velocity", "intruder")


class StepReader(Protocol):
    """How a kind reads its step: the body, and readers that each record a problem at
    ``file:line <step path>.<at>`` and return None. ``fail()`` marks the step as not
    built (its problems are reported; it is left out of the plan). Provided by the
    protocol parser (`rig.protocol.parse.StepBody`)."""

    kind: str  # the step's word, e.g. "pull"
    body: Mapping[str, Any]  # the step's mapping, its keys already checked
    where: str  # ``file:line key`` of the step
    name: str | None  # its ``name:``, checked
    fill: Mapping[str, Any]  # a sweep's values for what the body leaves out
    limits: RigLimits

    @property
    def ok(self) -> bool:
        """No reader has failed the step."""
        ...

    def fail(self) -> None:
        """The step is not built."""
        ...

    def add(self, message: str, *at: Hashable) -> None:
        """A problem at the step (or at ``at`` below it); the step may still be built."""
        ...

    def missing(self, key: str, hint: str) -> None:
        """"<kind> needs '<key>' (<hint>)", and the step is not built."""
        ...

    def duration(self, key: str, *, default: float | None = None,
                 allow_zero: bool = False) -> float | None:
        """The body's duration ``key`` [s] (``default`` when absent); a bad value fails
        the step."""
        ...

    def vibration(self, *, required: bool) -> Vibration | None:
        """The body's ``vibration``, else the sweep's, else None (a problem when
        ``required``); a bad value fails the step."""
        ...

    def record(self) -> dict[str, Record]:
        """The kind's recording defaults (as the protocol's top-level ``record`` changed
        them), overridden by the body's ``record``."""
        ...

    def attempt(self, read: Callable[[str], Any], *at: Hashable) -> Any:
        """``read(where)``, where is ``file:line`` of ``at``; None after recording the
        ConfigError it raised."""
        ...

    def quantity(self, raw: Any, unit: str, at: At, *, positive: bool = True,
                 what: str = "value", maximum: float | None = None) -> float | None: ...

    def duration_value(self, raw: Any, at: At, what: str, *,
                       positive: bool = True) -> float | None: ...

    def length(self, raw: Any, at: At, what: str) -> float | None: ...

    def velocity(self, raw: Any, at: At) -> float | None: ...

    def intruder(self, raw: Any, at: At) -> Intruder | None: ...

    def boolean(self, raw: Any, at: At) -> bool | None: ...

    def integer(self, raw: Any, at: At, minimum: int, maximum: int) -> int | None: ...

    def mapping(self, raw: Any, at: At, what: str) -> Mapping[str, Any] | None: ...

    def keys(self, raw: Mapping[str, Any], known: Iterable[str], at: At) -> None: ...


@dataclass
class Course:
    """A walk over a plan's steps in execution order, for the checks across steps: the
    stage's displacement since it was last homed, the intruder on the wire as far as the
    plan knows (None: unknown, e.g. after a person was at the cell)."""

    limits: RigLimits
    attended: bool
    unit_id: str = ""
    offset_m: float = 0.0
    intruder: Intruder | None = None


class StepKind(Generic[S]):
    """One kind of step. Subclass it in ``rig/steps/<kind>.py``, set the class
    attributes, implement the methods, and register an instance
    (`rig.steps.registry.register`)."""

    #: The word of the protocol language: ``- <name>: {...}``.
    name: ClassVar[str]
    #: The step's frozen dataclass (its fields in SI units, ``where`` and ``name``).
    step_type: ClassVar[type[Any]]
    #: The keys its body may have (with ``name``), in the order the messages list them.
    keys: ClassVar[tuple[str, ...]]
    #: What each channel (force, lid, accel) stores unless the protocol says otherwise;
    #: None: the kind has no ``record`` (the engine's own records, if any, apply).
    default_record: ClassVar[Mapping[str, Record] | None] = None
    #: The sweep variables it takes from a sweep when its body leaves them out:
    #: variable ("vibration", "velocity", "intruder") -> the dataclass field it fills.
    sweep_fields: ClassVar[Mapping[str, str]] = {}
    #: ``- <name>: "text"`` stands for ``{<text_key>: "text"}``.
    text_key: ClassVar[str | None] = None

    def parse(self, r: StepReader) -> S | None:
        """The step read from ``r.body``, or None when ``r`` failed it (each problem is
        recorded in ``r``). Read in the order the problems should be listed."""
        raise NotImplementedError

    def label(self, step: S) -> str:
        """The unit label of a step alone, e.g. "pull wire V=33 um/s vib=100 % 20 mm"."""
        raise NotImplementedError

    def seconds(self, step: S, limits: RigLimits) -> float:
        """How long the step takes on a rig with ``limits`` (DAQ time)."""
        raise NotImplementedError

    def data_bytes(self, step: S, limits: RigLimits) -> float:
        """Bytes the step stores: by default each channel of its ``record`` over
        `seconds` (see docs/protocols.md, Estimates)."""
        record: Mapping[str, Record] = getattr(step, "record", None) or {}
        return recorded_bytes(record, self.seconds(step, limits), limits)

    def check(self, step: S, course: Course) -> Iterable[str]:
        """Problems of the step where it falls in the plan (without ``where``), and
        ``course`` moved past it. By default none, and the course unchanged."""
        return ()

    def commands(self, step: S) -> StepRun:
        """The engine commands of one run of the step."""
        raise NotImplementedError


# -- data volume -------------------------------------------------------------------------
BYTES_PER_VALUE = 8  # float64, before compression, without metadata
STATS_VALUES = 4  # mean, rms, min, max per interval


def record_bytes(record: Record, span_s: float, hardware_rate_hz: float,
                 velocity_m_s: float | None = None) -> float:
    """Bytes one channel stores over ``span_s`` under ``record``."""
    r = resolve_auto(record, velocity_m_s, hardware_rate_hz)
    if r.mode == "off" or span_s <= 0:
        return 0.0
    if r.mode in ("raw", "decimate"):
        rate = r.rate_hz if r.rate_hz is not None else hardware_rate_hz
        return rate * span_s * BYTES_PER_VALUE
    assert r.interval_s is not None  # stats and snapshot have one (rig.vocabulary.values)
    intervals = math.ceil(span_s / r.interval_s - 1e-9)
    if r.mode == "stats":
        return intervals * STATS_VALUES * BYTES_PER_VALUE
    assert r.length_s is not None
    return intervals * r.length_s * hardware_rate_hz * BYTES_PER_VALUE


def recorded_bytes(record: Mapping[str, Record], span_s: float, limits: RigLimits,
                   velocity_m_s: float | None = None) -> float:
    """Bytes every channel of ``record`` stores over ``span_s``."""
    return sum(record_bytes(r, span_s, limits.rate(ch), velocity_m_s)
               for ch, r in record.items())


def engine_record_bytes(span_s: float, limits: RigLimits) -> float:
    """Bytes of the engine's own records (a tare, a return, a homing): force and lid
    stored as acquired."""
    return (limits.force_rate_hz + limits.lid_rate_hz) * span_s * BYTES_PER_VALUE
