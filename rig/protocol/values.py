"""The value forms of the protocol language: vibration levels, record policies,
intruders. Each ``parse_*`` takes what YAML gave and raises ConfigError naming
``where``; each ``format_*`` writes the canonical text that parses back to the same value.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from rig.errors import ConfigError
from rig.protocol import limits as bounds
from rig.protocol.model import RECORD_OFF, WIRE, Intruder, Record, Vibration
from rig.units import to_si

_SNAPSHOT = re.compile(r"^\s*(?P<length>.+?)\s+every\s+(?P<interval>.+?)\s*$")
_BARE_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")
G = 9.80665


def parse_vibration(value: Any, where: str) -> Vibration:
    """"100 %" (of max_drive_vpp), "3 Vpp" or "3 V", "0.2 g" (rms), or off (YAML false)."""
    if value is False or (isinstance(value, str) and value.strip().lower() == "off"):
        return Vibration("fraction", 0.0)
    if not isinstance(value, str) or _BARE_NUMBER.match(value):
        raise ConfigError(f"{where}: vibration {value!r} needs a unit: a drive level "
                          "'100 %', a voltage '3 Vpp' or a target rms acceleration '0.2 g'")
    if "%" in value:
        return Vibration("fraction", to_si(value, "", where=where))
    try:
        return Vibration("volts", to_si(value, "V", where=where))
    except ConfigError:
        pass
    try:
        return Vibration("rms", to_si(value, "m/s**2", where=where))
    except ConfigError:
        raise ConfigError(f"{where}: cannot read vibration {value!r}: expected a drive level"
                          " '100 %', a voltage '3 Vpp' or an rms acceleration '0.2 g'") from None


def format_vibration(v: Vibration) -> str:
    if v.kind == "fraction":
        return f"{v.value * 100:.12g} %"
    if v.kind == "volts":
        return f"{v.value:.12g} Vpp"
    return f"{v.value / G:.12g} g"


def parse_record(value: Any, where: str) -> Record:
    """One channel's policy: off, raw, auto, "1 kHz", {decimate: 10 Hz}, {stats: 1 s},
    "1 s every 1 min"."""
    if value is False or value is None:
        return RECORD_OFF
    if isinstance(value, Mapping):
        if len(value) != 1:
            raise ConfigError(f"{where}: a record mapping has one key, decimate or stats; "
                              f"got {dict(value)!r}")
        (key, arg), = value.items()
        if key == "decimate":
            return Record("decimate", rate_hz=_rate(arg, where, "decimate rate"))
        if key == "stats":
            return Record("stats", interval_s=_interval(arg, where, "stats interval"))
        raise ConfigError(f"{where}: unknown record form {key!r}; known: decimate, stats")
    if not isinstance(value, str):
        raise ConfigError(f"{where}: cannot read record policy {value!r}: expected off, raw, "
                          "auto, a rate '1 kHz', {decimate: 10 Hz}, {stats: 1 s} or "
                          "'1 s every 1 min'")
    text = value.strip()
    if text.lower() in ("off", "raw", "auto"):
        return Record(text.lower())  # type: ignore[arg-type]
    snap = _SNAPSHOT.match(text)
    if snap:
        length = _interval(snap["length"], where, "snapshot length")
        interval = _interval(snap["interval"], where, "snapshot interval")
        if length > interval:
            raise ConfigError(f"{where}: snapshot {value!r}: the length exceeds the interval")
        return Record("snapshot", interval_s=interval, length_s=length)
    return Record("raw", rate_hz=_rate(text, where, "record rate"))


def format_record(r: Record) -> str | dict[str, str]:
    if r.mode in ("off", "auto") or (r.mode == "raw" and r.rate_hz is None):
        return r.mode
    if r.mode == "raw":
        return f"{r.rate_hz:.12g} Hz"
    if r.mode == "decimate":
        return {"decimate": f"{r.rate_hz:.12g} Hz"}
    if r.mode == "stats":
        return {"stats": f"{r.interval_s:.12g} s"}
    return f"{r.length_s:.12g} s every {r.interval_s:.12g} s"


def parse_intruder(value: Any, where: str) -> Intruder:
    """``wire`` or ``{bead: 2 mm}`` (a bead of that diameter on the wire)."""
    if value == "wire":
        return WIRE
    if isinstance(value, Mapping) and set(value) == {"bead"}:
        diameter = _positive(value["bead"], "m", where, "bead diameter")
        if diameter > bounds.MAX_LENGTH_M:
            raise ConfigError(f"{where}: the bead diameter must be at most "
                              f"{bounds.MAX_LENGTH_M:g} m, got {value['bead']!r}")
        return Intruder("bead", diameter)
    shown = repr(value) if len(repr(value)) <= 80 else repr(value)[:77] + "..."
    raise ConfigError(f"{where}: intruder {shown}: expected 'wire' or {{bead: 2 mm}}")


def format_intruder(i: Intruder) -> str:
    return "wire" if i.bead_diameter_m is None else f"bead {i.bead_diameter_m * 1e3:.6g} mm"


def _positive(value: Any, unit: str, where: str, what: str) -> float:
    number = to_si(value, unit, where=where)
    if not number > 0:
        raise ConfigError(f"{where}: the {what} must be > 0, got {value!r}")
    return number


def _rate(value: Any, where: str, what: str) -> float:
    rate = _positive(value, "Hz", where, what)
    if rate > bounds.MAX_RATE_HZ:
        raise ConfigError(f"{where}: the {what} must be at most {bounds.MAX_RATE_HZ:g} Hz, "
                          f"got {value!r}")
    return rate


def _interval(value: Any, where: str, what: str) -> float:
    span = _positive(value, "s", where, what)
    if not bounds.MIN_INTERVAL_S <= span <= bounds.MAX_DURATION_S:
        raise ConfigError(f"{where}: the {what} must be in {bounds.MIN_INTERVAL_S:g} .. "
                          f"{bounds.MAX_DURATION_S:g} s, got {value!r}")
    return span
