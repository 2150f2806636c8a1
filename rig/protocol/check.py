"""Checks of protocol values against the rig: what the instruments can do.

`RigLimits` (``rig.vocabulary.rig_limits``) holds the numbers the checks need, taken
from a RigConfig (or the defaults when a protocol names no rig). Each ``check_*``
returns the problem as a message (without the ``file:line key`` prefix), or None;
``check_units`` walks the plan's steps in execution order, each kind checking where it
falls (`rig.steps.base.StepKind.check`).
"""

from __future__ import annotations

from rig.steps import registry
from rig.steps.base import Course
from rig.vocabulary.bounds import MAX_ACCEL_M_S2, MAX_DRIVE_VPP
from rig.vocabulary.faults import Interlocks
from rig.vocabulary.plan import Unit
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import G, Record, Vibration

MIN_VELOCITY_M_S = 1e-6  # the paper's range: 1e-6 .. 5e-3 m/s
MAX_VELOCITY_M_S = 5e-3


def check_velocity(v: float, limits: RigLimits) -> str | None:
    if not MIN_VELOCITY_M_S <= v <= MAX_VELOCITY_M_S:
        return (f"velocity {v:g} m/s is outside {MIN_VELOCITY_M_S:g} .. "
                f"{MAX_VELOCITY_M_S:g} m/s")
    if limits.known and v > limits.max_velocity_m_s:
        return (f"velocity {v:g} m/s is above the stage's max_velocity_m_s "
                f"{limits.max_velocity_m_s:g} m/s")
    return None


def check_vibration(v: Vibration, limits: RigLimits) -> str | None:
    if v.kind == "fraction" and not 0.0 <= v.value <= 1.0:
        return f"vibration {v.value * 100:g} % is outside 0 .. 100 %"
    if v.kind == "volts":
        if v.value < 0:
            return f"vibration {v.value:g} Vpp is negative"
        if v.value > MAX_DRIVE_VPP:
            return (f"vibration {v.value:g} Vpp is above the {MAX_DRIVE_VPP:g} Vpp a 33522B "
                    "generator can give")
        if limits.known and v.value > limits.max_drive_vpp:
            return (f"vibration {v.value:g} Vpp is above the generator's max_drive_vpp "
                    f"{limits.max_drive_vpp:g} Vpp")
    if v.kind == "rms" and v.value < 0:
        return f"vibration {v.value:g} m/s^2 rms is negative"
    if v.kind == "rms" and v.value > MAX_ACCEL_M_S2:
        return (f"vibration {v.value:g} m/s^2 rms is above {MAX_ACCEL_M_S2:g} m/s^2 (about "
                "100 g), beyond any accelerometer of the rig")
    return None


def check_record(channel: str, r: Record, limits: RigLimits) -> str | None:
    if not limits.known:
        return None
    hw = limits.rate(channel)
    if r.rate_hz is not None and r.rate_hz > hw:
        return (f"{channel} recorded at {r.rate_hz:g} Hz, faster than the channel's "
                f"rate_hz {hw:g} Hz in the rig config")
    for what, span in (("stats interval", r.interval_s), ("snapshot length", r.length_s)):
        if span is not None and span * hw < 1.0:
            return (f"{channel} {what} {span:g} s is shorter than one sample at "
                    f"{hw:g} Hz")
    return None


def check_units(units: tuple[Unit, ...], limits: RigLimits, attended: bool,
                interlocks: Interlocks | None = None) -> list[str]:
    """Checks across steps, in execution order; each problem is ``where: message``."""
    problems: list[str] = []
    seen: set[str] = set()

    def add(msg: str) -> None:
        if msg not in seen:
            seen.add(msg)
            problems.append(msg)

    course = Course(limits, attended)
    for unit in units:
        course.unit_id = unit.id
        for step in unit.steps:
            band = _outside_band(getattr(step, "vibration", None), interlocks)
            if band:
                add(f"{step.where}: {band}")
            for problem in registry.kind_of(step).check(step, course):
                add(f"{step.where}: {problem}")
    return problems


def _outside_band(v: Vibration | None, interlocks: Interlocks | None) -> str | None:
    """A target rms the accelerometer interlock would trip on at once."""
    if v is None or v.kind != "rms" or v.is_off or interlocks is None:
        return None
    lo, hi = interlocks.accel_rms_min_m_s2, interlocks.accel_rms_max_m_s2
    if (lo is not None and v.value < lo) or (hi is not None and v.value > hi):
        g = G
        return (f"the target vibration {v.value / g:g} g rms is outside the interlock band "
                f"interlocks.accel_rms [{(lo or 0) / g:g}, {(hi or float('inf')) / g:g}] g")
    return None
