"""``operator``: stop until a person confirms, the stage stopped and the drive off."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from rig.steps.base import Course, StepKind, StepReader, StepRun
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import shown


@dataclass(frozen=True)
class Operator:
    message: str
    where: str = ""
    name: str | None = None


class OperatorKind(StepKind[Operator]):
    name = "operator"
    step_type = Operator
    keys = ("message", "name")
    text_key = "message"  # - operator: "mount the 2 mm bead"

    def parse(self, r: StepReader) -> Operator | None:
        message = r.body.get("message")
        if not isinstance(message, str) or not message.strip():
            r.add(f"an operator step needs a message, got {shown(message)}", "message")
            return None
        return Operator(message.strip(), r.where, r.name)

    def label(self, step: Operator) -> str:
        return f"operator: {step.message}"

    def seconds(self, step: Operator, limits: RigLimits) -> float:
        return 0.0  # a person's time is unknown

    def check(self, step: Operator, course: Course) -> Iterable[str]:
        course.intruder = None  # a person may have changed the intruder
        if not course.attended:
            return [f"an operator step ({step.message!r}) in a protocol not marked "
                    "'attended: true': nobody would be there to confirm it"]
        return ()

    def commands(self, step: Operator) -> StepRun:
        yield c.AskOperator(step.message)


KIND = OperatorKind()
