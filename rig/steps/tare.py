"""``tare``: zero the force probe at rest, once the force has stopped drifting."""

from __future__ import annotations

from dataclasses import dataclass

from rig.steps.base import StepKind, StepReader, StepRun, engine_record_bytes
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import format_duration

DEFAULT_TARE_S = 1.0
#: A tare first waits for the force to stop drifting: at least two 30 s windows
#: (rig.engine.tare.TARE_WINDOW_S), usually no more after a preparation.
TARE_SETTLE_S = 60.0


@dataclass(frozen=True)
class Tare:
    duration_s: float = DEFAULT_TARE_S
    where: str = ""
    name: str | None = None


class TareKind(StepKind[Tare]):
    name = "tare"
    step_type = Tare
    keys = ("duration", "name")

    def parse(self, r: StepReader) -> Tare | None:
        dur = r.duration("duration", default=DEFAULT_TARE_S)
        if not r.ok or dur is None:
            return None
        return Tare(dur, r.where, r.name)

    def label(self, step: Tare) -> str:
        return f"tare {format_duration(step.duration_s)}"

    def seconds(self, step: Tare, limits: RigLimits) -> float:
        return TARE_SETTLE_S + step.duration_s

    def data_bytes(self, step: Tare, limits: RigLimits) -> float:
        # the engine's own record: force and lid as acquired
        return engine_record_bytes(self.seconds(step, limits), limits)

    def commands(self, step: Tare) -> StepRun:
        yield c.Tare(step.duration_s)


KIND = TareKind()
