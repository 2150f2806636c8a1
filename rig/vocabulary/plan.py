"""A plan as the engine receives it: units of work, each a tuple of steps, with the
protocol's policies. Built by ``rig.protocol`` (parse, expand, estimate), run by
``rig.engine``; neither needs the other to name these types.

A step is any frozen dataclass of a step kind (``rig.steps``): the engine sees only
what every step has (`Step`) and asks the step kinds' registry for its commands.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from rig.vocabulary.faults import FaultPolicy, Interlocks

ORDERS = ("sequential", "shuffled", "interleaved")


class Step(Protocol):
    """What every step of every kind has: where it is written (``file:line key``) and
    its optional ``name`` (in unit ids and by ``resume.prepare``)."""

    @property
    def where(self) -> str: ...

    @property
    def name(self) -> str | None: ...


class TimedStep(Step, Protocol):
    """A step that lasts a set time (a preparation, a wait)."""

    @property
    def duration_s(self) -> float: ...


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
class ResumePolicy:
    reprepare_after_idle_s: float | None = None  # None: never re-prepare on resume
    prepare_unit: str | None = None  # id of the unit whose prepare step is re-run
    prepare: TimedStep | None = None  # the prepare step re-run before the first unit not done
    #: After a crash of the daemon: "resume" the run by itself, or "wait" for an operator
    #: (None: the daemon's rule, unattended runs resume and attended ones wait).
    after_crash: str | None = None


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
