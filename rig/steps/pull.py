"""``pull``: drag the intruder through the packing at a constant velocity."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import ClassVar

from rig.steps.base import (
    Course,
    StepKind,
    StepReader,
    StepRun,
    engine_record_bytes,
    recorded_bytes,
)
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    WIRE,
    Intruder,
    Record,
    Vibration,
    format_intruder,
    format_velocity,
    vibration_text,
)

_AUTO = Record("auto")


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


def pull_time_s(pull: Pull) -> float:
    """Time the stage moves during the pull itself."""
    if pull.duration_s is not None:
        return pull.duration_s
    assert pull.distance_m is not None  # exactly one of the two is set
    return pull.distance_m / pull.velocity_m_s


class PullKind(StepKind[Pull]):
    name = "pull"
    step_type = Pull
    keys = ("intruder", "velocity", "distance", "duration", "vibration", "return", "settle",
            "record", "name")
    default_record: ClassVar[Mapping[str, Record]] = {
        "force": _AUTO, "lid": _AUTO, "accel": Record("snapshot", interval_s=60.0, length_s=1.0)}
    sweep_fields: ClassVar[Mapping[str, str]] = {
        "vibration": "vibration", "velocity": "velocity_m_s", "intruder": "intruder"}

    def parse(self, r: StepReader) -> Pull | None:
        body, fill = r.body, r.fill
        vib = r.vibration(required=True)
        intruder: Intruder | None
        if "intruder" in body:
            intruder = r.intruder(body["intruder"], ("intruder",))
            if intruder is None:
                r.fail()
        else:
            intruder = fill.get("intruder", WIRE)
        velocity: float | None = None
        if "velocity" in body:
            velocity = r.velocity(body["velocity"], ("velocity",))
            if velocity is None:
                r.fail()
        elif "velocity" in fill:
            velocity = fill["velocity"]
        else:
            r.add("pull needs 'velocity' (e.g. 33 um/s), here or in a sweep")
            r.fail()
        distance = pull_duration = None
        if ("distance" in body) == ("duration" in body):
            r.add("pull needs exactly one of 'distance' (e.g. 20 mm) and 'duration' (e.g. "
                  "10 min)")
            r.fail()
        elif "distance" in body:
            distance = r.length(body["distance"], ("distance",), "distance")
            if distance is None:
                r.fail()
        else:
            pull_duration = r.duration("duration")
        back: bool | None = False
        if "return" in body:
            back = r.boolean(body["return"], ("return",))
            if back is None:
                r.fail()
        settle = r.duration("settle", default=0.0, allow_zero=True)
        rec = r.record()
        if not r.ok or vib is None or intruder is None or velocity is None or settle is None:
            return None  # (ok: every one is set)
        return Pull(intruder, velocity, distance, pull_duration, vib, bool(back), settle, rec,
                    r.where, r.name)

    def label(self, step: Pull) -> str:
        return (f"pull {format_intruder(step.intruder)} V={format_velocity(step.velocity_m_s)}"
                f" vib={vibration_text(step.vibration)} {step.travel_m * 1e3:.4g} mm"
                + (" and back" if step.return_to_start else ""))

    def seconds(self, step: Pull, limits: RigLimits) -> float:
        back = step.travel_m / limits.max_velocity_m_s if step.return_to_start else 0.0
        return step.settle_s + pull_time_s(step) + back

    def data_bytes(self, step: Pull, limits: RigLimits) -> float:
        # the return is the engine's own record (force and lid as acquired); the settle
        # is stored as the pull is
        back = (engine_record_bytes(step.travel_m / limits.max_velocity_m_s, limits)
                if step.return_to_start else 0.0)
        return back + recorded_bytes(step.record, step.settle_s + pull_time_s(step), limits,
                                     step.velocity_m_s)

    def check(self, step: Pull, course: Course) -> Iterable[str]:
        problems = []
        if course.intruder is not None and step.intruder != course.intruder:
            problems.append(f"the intruder changes to {_name(step.intruder)} (unit "
                            f"{course.unit_id}) without an operator step before it: a "
                            "person must mount it")
        course.intruder = step.intruder
        reach = course.offset_m + step.travel_m
        limits = course.limits
        if limits.known and reach > limits.travel_m * (1 + 1e-12):
            problems.append(f"the pulls since the last home or return reach "
                            f"{reach * 1e3:g} mm, beyond the stage travel "
                            f"{limits.travel_m * 1e3:g} mm (travel_max_m - travel_min_m)")
        course.offset_m = course.offset_m if step.return_to_start else reach
        return problems

    def commands(self, step: Pull) -> StepRun:
        yield c.Mount(step.intruder)
        yield c.SetDrive(step.vibration)
        if step.settle_s > 0:
            yield c.Acquire("settle", step.settle_s, step.record)
        start = yield c.Position()
        yield c.Drag("pull", step.velocity_m_s, step.distance_m, step.duration_s, step.record,
                     intruder=step.intruder)
        if step.return_to_start:
            yield c.MoveTo(start)


def _name(i: Intruder) -> str:
    return "wire" if i.bead_diameter_m is None else f"bead {i.bead_diameter_m * 1e3:g} mm"


KIND = PullKind()
