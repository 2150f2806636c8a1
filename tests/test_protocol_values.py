"""The value forms round-trip: text -> value -> canonical text -> the same value."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.errors import ConfigError
from rig.protocol import Intruder, Record, Vibration
from rig.vocabulary.values import (
    format_intruder,
    format_record,
    format_vibration,
    parse_intruder,
    parse_record,
    parse_vibration,
)

FAST = settings(derandomize=True, max_examples=60, deadline=None)
positive = st.floats(1e-3, 1e4, allow_nan=False)


def _close(a: float | None, b: float | None) -> bool:
    return (a is None and b is None) or math.isclose(a, b, rel_tol=1e-9)  # type: ignore[arg-type]


@FAST
@given(st.sampled_from(["fraction", "volts", "rms"]), st.floats(0, 1, allow_nan=False))
def test_vibration_round_trips(kind, x):
    value = {"fraction": x, "volts": 10 * x, "rms": 9.80665 * x}[kind]
    v = Vibration(kind, value)
    back = parse_vibration(format_vibration(v), "w")
    assert back.kind == kind and math.isclose(back.value, value, rel_tol=1e-9, abs_tol=1e-15)


@FAST
@given(st.sampled_from(["raw", "decimate", "stats", "snapshot", "off", "auto"]),
       positive, positive)
def test_record_round_trips(mode, a, b):
    r = {"raw": Record("raw", rate_hz=a), "decimate": Record("decimate", rate_hz=a),
         "stats": Record("stats", interval_s=a),
         "snapshot": Record("snapshot", interval_s=max(a, b), length_s=min(a, b)),
         "off": Record("off"), "auto": Record("auto")}[mode]
    back = parse_record(format_record(r), "w")
    assert back.mode == r.mode
    assert _close(back.rate_hz, r.rate_hz) and _close(back.interval_s, r.interval_s)
    assert _close(back.length_s, r.length_s)


@FAST
@given(st.one_of(st.none(), st.floats(1e-3, 1e3)))  # mm, up to the 1 m bound on lengths
def test_intruder_round_trips(d_mm):
    i = Intruder("wire") if d_mm is None else Intruder("bead", d_mm * 1e-3)
    text = format_intruder(i)
    raw = "wire" if d_mm is None else {"bead": text.removeprefix("bead ")}
    back = parse_intruder(raw, "w")
    assert back.name == i.name
    if d_mm is None:
        assert back.bead_diameter_m is None
    else:  # written with 6 significant digits, in mm
        assert math.isclose(back.bead_diameter_m, i.bead_diameter_m, rel_tol=1e-5)


@pytest.mark.parametrize(("text", "kind", "value"), [
    ("100 %", "fraction", 1.0), ("0 %", "fraction", 0.0), ("3 Vpp", "volts", 3.0),
    ("3 V", "volts", 3.0), ("0.2 g", "rms", 0.2 * 9.80665), (False, "fraction", 0.0),
    ("off", "fraction", 0.0)])
def test_vibration_forms(text, kind, value):
    v = parse_vibration(text, "w")
    assert v.kind == kind and v.value == pytest.approx(value)


@pytest.mark.parametrize(("raw", "want"), [
    ("raw", Record("raw")), ("auto", Record("auto")), (False, Record("off")),
    ("1 kHz", Record("raw", rate_hz=1000.0)), ("100 Hz", Record("raw", rate_hz=100.0)),
    ({"decimate": "10 Hz"}, Record("decimate", rate_hz=10.0)),
    ({"stats": "1 s"}, Record("stats", interval_s=1.0)),
    ("1 s every 1 min", Record("snapshot", interval_s=60.0, length_s=1.0))])
def test_record_forms(raw, want):
    assert parse_record(raw, "w") == want


@pytest.mark.parametrize("raw", ["3", 3, "1 m/s", "loud"])
def test_vibration_refuses(raw):
    with pytest.raises(ConfigError, match=r"^w: "):
        parse_vibration(raw, "w")
