"""How long a plan takes and how much data it stores, from its steps and the rig.

Durations: the written durations, pulls at their velocity (plus the return at the
stage's max velocity), a home as a full-travel move at max velocity (an upper bound),
operator steps as zero (a person's time is unknown). Data volume: 8 bytes per stored
value (float64, before compression, without metadata).
"""

from __future__ import annotations

import math

from rig.protocol.check import Limits
from rig.protocol.model import (
    FrequencyResponse,
    Home,
    Operator,
    Prepare,
    Pull,
    Record,
    Step,
    Tare,
    Wait,
)

BYTES_PER_VALUE = 8
AUTO_SAMPLE_SPACING_M = 1e-6  # "auto" stores one sample per micrometre of travel
AUTO_MIN_RATE_HZ = 1.0
STATS_VALUES = 4  # mean, rms, min, max per interval


def auto_rate(velocity_m_s: float | None, hardware_rate_hz: float) -> float:
    """The stored rate of an ``auto`` channel: one sample per 1 um of travel at
    ``velocity_m_s``, at least 1 S/s, at most the hardware rate. So a 1 um/s pull stores
    1 S/s for its 5 hours, and a pull at 1 mm/s or faster the full hardware rate; a step
    that does not move (None or 0) stores 1 S/s."""
    wanted = abs(velocity_m_s or 0.0) / AUTO_SAMPLE_SPACING_M
    return min(hardware_rate_hz, max(AUTO_MIN_RATE_HZ, wanted))


def resolve_auto(record: Record, velocity_m_s: float | None, hardware_rate_hz: float) -> Record:
    """What ``auto`` stands for (as rig.acquisition stores it): raw when
    :func:`auto_rate` reaches the hardware rate, else decimation to it. Other policies are
    returned unchanged."""
    if record.mode != "auto":
        return record
    rate = auto_rate(velocity_m_s, hardware_rate_hz)
    return Record("raw") if rate >= hardware_rate_hz else Record("decimate", rate_hz=rate)


def record_bytes(record: Record, span_s: float, hardware_rate_hz: float,
                 velocity_m_s: float | None = None) -> float:
    """Bytes one channel stores over ``span_s`` under ``record``."""
    r = resolve_auto(record, velocity_m_s, hardware_rate_hz)
    if r.mode == "off" or span_s <= 0:
        return 0.0
    if r.mode in ("raw", "decimate"):
        rate = r.rate_hz if r.rate_hz is not None else hardware_rate_hz
        return rate * span_s * BYTES_PER_VALUE
    intervals = math.ceil(span_s / r.interval_s - 1e-9)  # type: ignore[operator]
    if r.mode == "stats":
        return intervals * STATS_VALUES * BYTES_PER_VALUE
    return intervals * r.length_s * hardware_rate_hz * BYTES_PER_VALUE  # type: ignore[operator]


def pull_time_s(pull: Pull) -> float:
    """Time the stage moves during the pull itself."""
    if pull.duration_s is not None:
        return pull.duration_s
    return pull.distance_m / pull.velocity_m_s  # type: ignore[operator]


#: A tare first waits for the force to stop drifting: at least two 10 s windows
#: (rig.engine.tare.TARE_WINDOW_S), usually no more.
TARE_SETTLE_S = 20.0


def _raw_force_and_lid(span_s: float, limits: Limits) -> float:
    """Bytes of the engine's own records (tare, return, homing): force and lid raw."""
    return (limits.force_rate_hz + limits.lid_rate_hz) * span_s * BYTES_PER_VALUE


def step_seconds(step: Step, limits: Limits) -> float:
    if isinstance(step, Tare):
        return TARE_SETTLE_S + step.duration_s
    if isinstance(step, Prepare | Wait):
        return step.duration_s
    if isinstance(step, Pull):
        back = step.travel_m / limits.max_velocity_m_s if step.return_to_start else 0.0
        return step.settle_s + pull_time_s(step) + back
    if isinstance(step, FrequencyResponse):
        return len(step.frequencies_hz) * step.dwell_s
    if isinstance(step, Home):
        return limits.travel_m / limits.max_velocity_m_s
    assert isinstance(step, Operator)
    return 0.0


def step_bytes(step: Step, limits: Limits) -> float:
    engine_own = 0.0  # what the engine records whatever the step says
    if isinstance(step, Tare | Home):
        engine_own = _raw_force_and_lid(step_seconds(step, limits), limits)
    elif isinstance(step, Pull) and step.return_to_start:
        engine_own = _raw_force_and_lid(step.travel_m / limits.max_velocity_m_s, limits)
    record = getattr(step, "record", None)
    if not record:
        return engine_own
    velocity = None
    if isinstance(step, Pull):
        span = step.settle_s + pull_time_s(step)  # the settle is stored as the pull is
        velocity = step.velocity_m_s
    else:
        span = step_seconds(step, limits)
    return engine_own + sum(record_bytes(r, span, limits.rate(ch), velocity)
                            for ch, r in record.items())


def steps_estimate(steps: tuple[Step, ...], limits: Limits) -> tuple[float, int]:
    """(seconds, bytes) of a sequence of steps."""
    seconds = sum(step_seconds(s, limits) for s in steps)
    return seconds, round(sum(step_bytes(s, limits) for s in steps))
