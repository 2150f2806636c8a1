"""``prepare``: vibrate to compact the packing, for a time or until the lid settles."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from rig.steps.base import StepKind, StepReader, StepRun
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    RECORD_OFF,
    Plateau,
    Record,
    Vibration,
    format_duration,
    vibration_text,
)


@dataclass(frozen=True)
class Prepare:
    vibration: Vibration
    duration_s: float
    plateau: Plateau | None
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None


class PrepareKind(StepKind[Prepare]):
    name = "prepare"
    step_type = Prepare
    keys = ("vibration", "duration", "until_plateau", "record", "name")
    # A preparation lasts hours: one accelerometer second every 10 min shows the
    # vibration held (and feeds its interlock) at a tenth of the samples of one a minute.
    default_record: ClassVar[Mapping[str, Record]] = {
        "force": RECORD_OFF, "lid": Record("stats", interval_s=1.0),
        "accel": Record("snapshot", interval_s=600.0, length_s=1.0)}
    sweep_fields: ClassVar[Mapping[str, str]] = {"vibration": "vibration"}

    def parse(self, r: StepReader) -> Prepare | None:
        vib = r.vibration(required=True)
        dur = r.duration("duration")
        if "duration" not in r.body:
            r.missing("duration", "e.g. 4 h")
        plateau = _plateau(r)
        rec = r.record()
        if not r.ok or vib is None or dur is None:  # (ok: both are set)
            return None
        return Prepare(vib, dur, plateau, rec, r.where, r.name)

    def label(self, step: Prepare) -> str:
        return f"prepare {vibration_text(step.vibration)} for {format_duration(step.duration_s)}"

    def seconds(self, step: Prepare, limits: RigLimits) -> float:
        return step.duration_s

    def commands(self, step: Prepare) -> StepRun:
        yield c.SetDrive(step.vibration)
        yield c.Acquire("prepare", step.duration_s, step.record, plateau=step.plateau)


def _plateau(r: StepReader) -> Plateau | None:
    """``until_plateau: {window: 10 min, tolerance: 5 um}``, or None when absent."""
    raw = r.body.get("until_plateau")
    if raw is None:
        return None
    at = ("until_plateau",)
    got = r.mapping(raw, at, "until_plateau")
    if got is None:
        r.fail()
        return None
    r.keys(got, ("window", "tolerance"), at)
    window = tolerance = None
    for key in ("window", "tolerance"):
        if key not in got:
            r.add(f"until_plateau needs '{key}' (e.g. window: 10 min, tolerance: 5 um)", *at)
    if "window" in got:
        window = r.duration_value(got["window"], (*at, "window"), "window")
    if "tolerance" in got:
        tolerance = r.length(got["tolerance"], (*at, "tolerance"), "tolerance")
    if window is None or tolerance is None:
        r.fail()
        return None
    return Plateau(window, tolerance)


KIND = PrepareKind()
