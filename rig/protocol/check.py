"""Checks of protocol values against the rig: what the instruments can do.

``Limits`` holds the numbers the checks need, taken from a RigConfig (or the defaults
when a protocol names no rig). Each ``check_*`` returns the problem as a message
(without the ``file:line key`` prefix), or None.
"""

from __future__ import annotations

from dataclasses import dataclass

from rig.config import RigConfig
from rig.protocol.limits import MAX_ACCEL_M_S2, MAX_DRIVE_VPP
from rig.protocol.model import (
    Home,
    Interlocks,
    Intruder,
    Operator,
    Pull,
    Record,
    Unit,
    Vibration,
)

MIN_VELOCITY_M_S = 1e-6  # the paper's range: 1e-6 .. 5e-3 m/s
MAX_VELOCITY_M_S = 5e-3


@dataclass(frozen=True)
class Limits:
    """What the rig allows, SI. ``known`` is False when no rig config was given: the
    numbers are then the defaults and only used for estimates."""

    max_drive_vpp: float = 10.0
    max_velocity_m_s: float = 5e-3
    travel_m: float = 0.1
    force_rate_hz: float = 1000.0
    lid_rate_hz: float = 100.0
    accel_rate_hz: float = 25600.0
    known: bool = False

    @classmethod
    def from_rig(cls, rig: RigConfig | None) -> Limits:
        if rig is None:
            return cls()
        d = cls()
        gen, stage, daq = rig.generator, rig.stage, rig.daq
        return cls(
            max_drive_vpp=gen.max_drive_vpp if gen else d.max_drive_vpp,
            max_velocity_m_s=stage.max_velocity_m_s if stage else d.max_velocity_m_s,
            travel_m=(stage.travel_max_m - stage.travel_min_m) if stage else d.travel_m,
            force_rate_hz=daq.force.rate_hz if daq and daq.force else d.force_rate_hz,
            lid_rate_hz=daq.lid.rate_hz if daq and daq.lid else d.lid_rate_hz,
            accel_rate_hz=daq.accel.rate_hz if daq and daq.accel else d.accel_rate_hz,
            known=True,
        )

    def rate(self, channel: str) -> float:
        return {"force": self.force_rate_hz, "lid": self.lid_rate_hz,
                "accel": self.accel_rate_hz}[channel]


def check_velocity(v: float, limits: Limits) -> str | None:
    if not MIN_VELOCITY_M_S <= v <= MAX_VELOCITY_M_S:
        return (f"velocity {v:g} m/s is outside {MIN_VELOCITY_M_S:g} .. "
                f"{MAX_VELOCITY_M_S:g} m/s")
    if limits.known and v > limits.max_velocity_m_s:
        return (f"velocity {v:g} m/s is above the stage's max_velocity_m_s "
                f"{limits.max_velocity_m_s:g} m/s")
    return None


def check_vibration(v: Vibration, limits: Limits) -> str | None:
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


def check_record(channel: str, r: Record, limits: Limits) -> str | None:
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


def check_units(units: tuple[Unit, ...], limits: Limits, attended: bool,
                interlocks: Interlocks | None = None) -> list[str]:
    """Checks across steps, in execution order; each problem is ``where: message``."""
    problems: list[str] = []
    seen: set[str] = set()

    def add(msg: str) -> None:
        if msg not in seen:
            seen.add(msg)
            problems.append(msg)

    offset = 0.0  # stage displacement from where it was homed
    intruder: Intruder | None = None
    for unit in units:
        for step in unit.steps:
            band = _outside_band(getattr(step, "vibration", None), interlocks)
            if band:
                add(f"{step.where}: {band}")
            if isinstance(step, Operator):
                intruder = None  # a person may have changed the intruder
                if not attended:
                    add(f"{step.where}: an operator step ({step.message!r}) in a protocol not"
                        " marked 'attended: true': nobody would be there to confirm it")
            elif isinstance(step, Home):
                offset = 0.0
            elif isinstance(step, Pull):
                if intruder is not None and step.intruder != intruder:
                    add(f"{step.where}: the intruder changes to {_name(step.intruder)} "
                        f"(unit {unit.id}) without an operator step before it: "
                        "a person must mount it")
                intruder = step.intruder
                reach = offset + step.travel_m
                if limits.known and reach > limits.travel_m * (1 + 1e-12):
                    add(f"{step.where}: the pulls since the last home or return reach "
                        f"{reach * 1e3:g} mm, beyond the stage travel "
                        f"{limits.travel_m * 1e3:g} mm (travel_max_m - travel_min_m)")
                offset = offset if step.return_to_start else reach
    return problems


def _outside_band(v: Vibration | None, interlocks: Interlocks | None) -> str | None:
    """A target rms the accelerometer interlock would trip on at once."""
    if v is None or v.kind != "rms" or v.is_off or interlocks is None:
        return None
    lo, hi = interlocks.accel_rms_min_m_s2, interlocks.accel_rms_max_m_s2
    if (lo is not None and v.value < lo) or (hi is not None and v.value > hi):
        g = 9.80665
        return (f"the target vibration {v.value / g:g} g rms is outside the interlock band "
                f"interlocks.accel_rms [{(lo or 0) / g:g}, {(hi or float('inf')) / g:g}] g")
    return None


def _name(i: Intruder) -> str:
    return "wire" if i.bead_diameter_m is None else f"bead {i.bead_diameter_m * 1e3:g} mm"
