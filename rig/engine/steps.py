"""Each protocol step as a small generator of engine commands.

The generators hold no instrument, clock or file: they say what happens in what order,
and receive each command's result from the engine.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any

from rig.engine import commands as c

StepRun = Generator[Any, Any, None]


def prepare(step: Any) -> StepRun:
    yield c.SetDrive(step.vibration)
    yield c.Acquire("prepare", step.duration_s, step.record, plateau=step.plateau)


def tare(step: Any) -> StepRun:
    yield c.Tare(step.duration_s)


def pull(step: Any) -> StepRun:
    yield c.Mount(step.intruder)
    yield c.SetDrive(step.vibration)
    if step.settle_s > 0:
        yield c.Acquire("settle", step.settle_s, step.record)
    start = yield c.Position()
    yield c.Drag("pull", step.velocity_m_s, step.distance_m, step.duration_s, step.record,
                 intruder=step.intruder)
    if step.return_to_start:
        yield c.MoveTo(start)


def frequency_response(step: Any) -> StepRun:
    for f in step.frequencies_hz:
        yield c.SetDrive(step.vibration, frequency_hz=f)
        if step.dwell_s > 0:
            yield c.Acquire("dwell", step.dwell_s)
        yield c.MeasureAccel(_snapshot_length(step), "frequency_response",
                             {"frequency": f})
    yield c.SetDrive(step.vibration, frequency_hz=None)  # back to the rig's frequency


def _snapshot_length(step: Any) -> float:
    accel = (step.record or {}).get("accel")
    length = getattr(accel, "length_s", None)
    return float(length) if length else 1.0


def wait(step: Any) -> StepRun:
    if step.vibration is not None:
        yield c.SetDrive(step.vibration)
    yield c.Acquire("wait", step.duration_s)


def home(step: Any) -> StepRun:
    yield c.Home()


def operator(step: Any) -> StepRun:
    yield c.AskOperator(step.message)


RUNNERS: dict[str, Callable[[Any], StepRun]] = {
    "Prepare": prepare, "Tare": tare, "Pull": pull, "FrequencyResponse": frequency_response,
    "Wait": wait, "Home": home, "Operator": operator,
}


def run_step(step: Any) -> StepRun:
    """The generator of ``step`` (a rig.protocol step dataclass)."""
    try:
        runner = RUNNERS[type(step).__name__]
    except KeyError:
        raise TypeError(f"the engine has no runner for step {type(step).__name__}") from None
    return runner(step)
