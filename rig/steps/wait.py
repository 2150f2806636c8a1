"""``wait``: let time pass, the drive off or at a level, recording the lid."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

from rig.steps.base import StepKind, StepReader, StepRun
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import RECORD_OFF, Record, Vibration, format_duration, vibration_text


@dataclass(frozen=True)
class Wait:
    duration_s: float
    vibration: Vibration | None  # None: the drive is off
    where: str = ""
    record: Mapping[str, Record] = field(default_factory=dict)
    name: str | None = None


class WaitKind(StepKind[Wait]):
    name = "wait"
    step_type = Wait
    keys = ("duration", "vibration", "record", "name")
    default_record: ClassVar[Mapping[str, Record]] = {
        "force": RECORD_OFF, "lid": Record("stats", interval_s=1.0), "accel": RECORD_OFF}
    sweep_fields: ClassVar[Mapping[str, str]] = {"vibration": "vibration"}

    def parse(self, r: StepReader) -> Wait | None:
        dur = r.duration("duration")
        if "duration" not in r.body:
            r.missing("duration", "e.g. 10 min")
        vib = r.vibration(required=False)
        rec = r.record()
        if not r.ok or dur is None:
            return None  # (ok: the duration is set)
        return Wait(dur, vib, r.where, rec, r.name)

    def label(self, step: Wait) -> str:
        return f"wait {format_duration(step.duration_s)} vib={vibration_text(step.vibration)}"

    def seconds(self, step: Wait, limits: RigLimits) -> float:
        return step.duration_s

    def commands(self, step: Wait) -> StepRun:
        if step.vibration is not None:
            yield c.SetDrive(step.vibration)
        yield c.Acquire("wait", step.duration_s)


KIND = WaitKind()
