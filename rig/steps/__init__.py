"""Step kinds: each kind of protocol step in one module (``rig/steps/<kind>.py``), all
in one registry (`rig.steps.registry`). See docs/steps.md for how to add one.

Below the protocol and the engine, above the vocabulary: a kind imports neither the
parser nor the engine.
"""

from rig.steps.base import Course, StepKind, StepReader, StepRun
from rig.steps.frequency_response import FrequencyResponse
from rig.steps.home import Home
from rig.steps.operator import Operator
from rig.steps.prepare import Prepare
from rig.steps.pull import Pull
from rig.steps.registry import (
    commands_of,
    kind_named,
    kind_of,
    kinds,
    register,
    unregister,
)
from rig.steps.tare import Tare
from rig.steps.wait import Wait

__all__ = [
    "Course", "FrequencyResponse", "Home", "Operator", "Prepare", "Pull", "StepKind",
    "StepReader", "StepRun", "Tare", "Wait", "commands_of", "kind_named", "kind_of", "kinds",
    "register", "unregister",
]
