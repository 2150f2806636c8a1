"""``frequency_response``: step the drive frequency, measuring the accelerometer's rms."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from rig.steps.base import At, StepKind, StepReader, StepRun
from rig.vocabulary import bounds
from rig.vocabulary import commands as c
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import RECORD_OFF, Record, Vibration, vibration_text

DEFAULT_DWELL_S = 2.0
FULL = Vibration("fraction", 1.0)


@dataclass(frozen=True)
class FrequencyResponse:
    frequencies_hz: tuple[float, ...]
    vibration: Vibration
    dwell_s: float
    record: Mapping[str, Record]
    where: str = ""
    name: str | None = None


class FrequencyResponseKind(StepKind[FrequencyResponse]):
    name = "frequency_response"
    step_type = FrequencyResponse
    keys = ("frequencies", "vibration", "dwell", "record", "name")
    default_record: ClassVar[Mapping[str, Record]] = {
        "force": RECORD_OFF, "lid": RECORD_OFF, "accel": Record("stats", interval_s=1.0)}
    sweep_fields: ClassVar[Mapping[str, str]] = {"vibration": "vibration"}

    def parse(self, r: StepReader) -> FrequencyResponse | None:
        freqs = _frequencies(r, r.body.get("frequencies"), ("frequencies",))
        if freqs is None:
            r.fail()
        vib = r.vibration(required=False)
        vib = FULL if vib is None and r.ok else vib
        dwell = r.duration("dwell", default=DEFAULT_DWELL_S)
        if freqs is not None and dwell is not None \
                and len(freqs) * dwell > bounds.MAX_DURATION_S:
            r.add(f"{len(freqs)} frequencies x {dwell:g} s take longer than a year "
                  f"({bounds.MAX_DURATION_S:g} s)", "dwell")
            r.fail()
        rec = r.record()
        if not r.ok or freqs is None or vib is None or dwell is None:
            return None  # (ok: every one is set)
        return FrequencyResponse(freqs, vib, dwell, rec, r.where, r.name)

    def label(self, step: FrequencyResponse) -> str:
        f = step.frequencies_hz
        return (f"frequency response {f[0]:g}..{f[-1]:g} Hz ({len(f)} points) "
                f"at {vibration_text(step.vibration)}")

    def seconds(self, step: FrequencyResponse, limits: RigLimits) -> float:
        return len(step.frequencies_hz) * step.dwell_s

    def commands(self, step: FrequencyResponse) -> StepRun:
        for f in step.frequencies_hz:
            yield c.SetDrive(step.vibration, frequency_hz=f)
            if step.dwell_s > 0:
                yield c.Acquire("dwell", step.dwell_s)
            yield c.MeasureAccel(_snapshot_length(step), "frequency_response",
                                 {"frequency": f})
        yield c.SetDrive(step.vibration, frequency_hz=None)  # back to the rig's frequency


def _snapshot_length(step: FrequencyResponse) -> float:
    accel = (step.record or {}).get("accel")
    length = getattr(accel, "length_s", None)
    return float(length) if length else 1.0


def _frequencies(r: StepReader, raw: Any, at: At) -> tuple[float, ...] | None:
    if raw is None:
        r.add("frequency_response needs 'frequencies': a list, or {from: 50 Hz, to: 1000 Hz, "
              "step: 10 Hz} or {..., points: 40, log: true}", *at)
        return None
    freqs: tuple[float, ...] | None
    if isinstance(raw, list):
        if not raw:
            r.add("the list of frequencies is empty", *at)
            return None
        if len(raw) > bounds.MAX_FREQUENCIES:
            r.add(f"{len(raw)} frequencies, more than the {bounds.MAX_FREQUENCIES} a "
                  "frequency_response may step through", *at)
            return None
        out = [_frequency(r, f, (*at, i)) for i, f in enumerate(raw)]
        freqs = None if None in out else tuple(f for f in out if f is not None)
    else:
        freqs = _frequency_range(r, raw, at)
    if freqs is None:
        return None
    nyquist = r.limits.accel_rate_hz / 2
    if r.limits.known and max(freqs) > nyquist:
        r.add(f"{max(freqs):g} Hz is above half the accelerometer's rate ({nyquist:g} Hz): "
              "its rms could not be measured", *at)
        return None
    return freqs


def _frequency(r: StepReader, raw: Any, at: At, what: str = "frequency") -> float | None:
    return r.quantity(raw, "Hz", at, what=what, maximum=bounds.MAX_RATE_HZ)


def _frequency_range(r: StepReader, raw: Any, at: At) -> tuple[float, ...] | None:
    got = r.mapping(raw, at, "frequencies")
    if got is None:
        return None
    r.keys(got, ("from", "to", "step", "points", "log"), at)
    lo = _frequency(r, got.get("from"), (*at, "from"), "from")
    hi = _frequency(r, got.get("to"), (*at, "to"), "to")
    log = bool(r.boolean(got["log"], (*at, "log"))) if "log" in got else False
    if ("step" in got) == ("points" in got):
        r.add("give exactly one of 'step' (e.g. 10 Hz) and 'points' (e.g. 40)", *at)
        return None
    if lo is None or hi is None:
        return None
    if not lo < hi:
        r.add(f"'from' ({got['from']!r}) must be below 'to' ({got['to']!r})", *at)
        return None
    if "points" in got:
        n = r.integer(got["points"], (*at, "points"), 2, bounds.MAX_FREQUENCIES)
        if n is None:
            return None
        grid = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
        return tuple(float(f) for f in grid)
    if log:
        r.add("log needs 'points', not 'step'", *at, "log")
        return None
    step = _frequency(r, got["step"], (*at, "step"), "step")
    if step is None:
        return None
    intervals = (hi - lo) / step * (1 + 1e-12)  # counted before any list is made
    if not intervals < bounds.MAX_FREQUENCIES:
        r.add(f"{lo:g} Hz to {hi:g} Hz in steps of {step:g} Hz makes {intervals + 1:.4g} "
              f"frequencies, more than the {bounds.MAX_FREQUENCIES} a frequency_response "
              "may step through", *at)
        return None
    n = int(np.floor(intervals)) + 1
    return tuple(float(lo + k * step) for k in range(n))


KIND = FrequencyResponseKind()
