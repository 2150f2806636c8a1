"""``home``: move the stage to its reference position."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from rig.steps.base import Course, StepKind, StepReader, StepRun, engine_record_bytes
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits


@dataclass(frozen=True)
class Home:
    where: str = ""
    name: str | None = None


class HomeKind(StepKind[Home]):
    name = "home"
    step_type = Home
    keys = ("name",)

    def parse(self, r: StepReader) -> Home | None:
        return Home(r.where, r.name)

    def label(self, step: Home) -> str:
        return "home"

    def seconds(self, step: Home, limits: RigLimits) -> float:
        # a full-travel move at the stage's max velocity: an upper bound
        return limits.travel_m / limits.max_velocity_m_s

    def data_bytes(self, step: Home, limits: RigLimits) -> float:
        # the engine's own record: force and lid as acquired
        return engine_record_bytes(self.seconds(step, limits), limits)

    def check(self, step: Home, course: Course) -> Iterable[str]:
        course.offset_m = 0.0
        return ()

    def commands(self, step: Home) -> StepRun:
        yield c.Home()


KIND = HomeKind()
