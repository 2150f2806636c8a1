"""How long a plan takes and how much data it stores, from its steps and the rig.

Each step kind says its own (`rig.steps.base.StepKind.seconds` / ``data_bytes``): the
written durations, pulls at their velocity (plus the return at the stage's max
velocity), a home as a full-travel move at max velocity (an upper bound), operator
steps as zero (a person's time is unknown). Data volume: 8 bytes per stored value
(float64, before compression, without metadata).
"""

from __future__ import annotations

from rig.steps import registry
from rig.steps.base import BYTES_PER_VALUE, STATS_VALUES, record_bytes
from rig.vocabulary.plan import Step
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    AUTO_MIN_RATE_HZ,
    AUTO_SAMPLE_SPACING_M,
    auto_rate,
    resolve_auto,
)

__all__ = ["AUTO_MIN_RATE_HZ", "AUTO_SAMPLE_SPACING_M", "BYTES_PER_VALUE", "STATS_VALUES",
           "auto_rate", "record_bytes", "resolve_auto", "step_bytes", "step_seconds",
           "steps_estimate"]


def step_seconds(step: Step, limits: RigLimits) -> float:
    """How long ``step`` takes (DAQ time)."""
    return registry.kind_of(step).seconds(step, limits)


def step_bytes(step: Step, limits: RigLimits) -> float:
    """Bytes ``step`` stores."""
    return registry.kind_of(step).data_bytes(step, limits)


def steps_estimate(steps: tuple[Step, ...], limits: RigLimits) -> tuple[float, int]:
    """(seconds, bytes) of a sequence of steps."""
    seconds = sum(step_seconds(s, limits) for s in steps)
    return seconds, round(sum(step_bytes(s, limits) for s in steps))
