"""The value types both the protocol and the engine speak, and their text forms.

Vibration levels, recording policies, plateaus and intruders, as frozen dataclasses in
SI units. Each ``parse_*`` takes what YAML gave and raises ConfigError naming
``where``; each ``format_*`` writes the canonical text that parses back to the same
value. ``auto_rate`` / ``resolve_auto`` say what the ``auto`` recording policy stores.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from scipy.constants import g as scipy_g

from rig.errors import ConfigError
from rig.units import to_si
from rig.vocabulary import bounds

CHANNELS = ("force", "lid", "accel")

VibrationKind = Literal["fraction", "volts", "rms"]
RecordMode = Literal["off", "raw", "auto", "decimate", "stats", "snapshot"]


@dataclass(frozen=True)
class Vibration:
    """A drive level: ``fraction`` of the rig's max_drive_vpp (0..1), ``volts`` peak to
    peak at the generator, or ``rms``, a target rms acceleration in m/s^2 that the engine
    reaches by a calibration against the accelerometer."""

    kind: VibrationKind
    value: float

    @property
    def is_off(self) -> bool:
        return self.value == 0.0


OFF = Vibration("fraction", 0.0)


@dataclass(frozen=True)
class Record:
    """How one channel is stored during one step (see docs/protocols.md)."""

    mode: RecordMode
    rate_hz: float | None = None  # raw: acquired rate (None: the hardware rate); decimate
    interval_s: float | None = None  # stats: one row per interval; snapshot: period
    length_s: float | None = None  # snapshot: length of each snapshot


RECORD_OFF = Record("off")


@dataclass(frozen=True)
class Plateau:
    """Stop a preparation early once the lid height moved less than ``tolerance_m`` over
    the last ``window_s``."""

    window_s: float
    tolerance_m: float


@dataclass(frozen=True)
class Intruder:
    """What is dragged: ``wire`` alone, or ``bead`` (a bead of ``bead_diameter_m`` glued
    on the wire)."""

    name: Literal["wire", "bead"]
    bead_diameter_m: float | None = None


WIRE = Intruder("wire")

AUTO_SAMPLE_SPACING_M = 1e-6  # "auto" stores one sample per micrometre of travel
AUTO_MIN_RATE_HZ = 1.0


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


_SNAPSHOT = re.compile(r"^\s*(?P<length>.+?)\s+every\s+(?P<interval>.+?)\s*$")
_BARE_NUMBER = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")
G = scipy_g  # standard gravity, m/s^2 (scipy.constants: one value everywhere)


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
    if isinstance(value, int | float) and not isinstance(value, bool) and value != 0:
        return Record("raw", rate_hz=_rate(value, where, "record rate"))  # 1000: no unit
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
    raise ConfigError(f"{where}: intruder {shown(value)}: expected 'wire' or {{bead: 2 mm}}")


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


def shown(value: object) -> str:
    """``repr`` of a value for a message, cut to a line (a value can be 1 MiB of YAML)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def vibration_text(v: Vibration | None) -> str:
    """A level for a label: its canonical text, or ``off`` (None: the drive is off)."""
    return "off" if v is None else format_vibration(v)


def format_velocity(v: float) -> str:
    """A velocity for a label: "3.3 um/s" below 1 mm/s, else "1 mm/s"."""
    return f"{v * 1e6:.4g} um/s" if v < 1e-3 else f"{v * 1e3:.4g} mm/s"


def format_duration(s: float) -> str:
    """A duration for a label: "4 h", "10 min", "30 s"."""
    for unit, size in (("h", 3600.0), ("min", 60.0)):
        if s >= size:
            return f"{s / size:.4g} {unit}"
    return f"{s:.4g} s"
