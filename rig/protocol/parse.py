"""Protocol YAML -> a parsed document, collecting every problem with its file:line key.

A problem never stops the parse: each is recorded and the parse goes on with what it
can read, so that ``rig validate`` lists them all at once.
"""

from __future__ import annotations

import dataclasses
import difflib
import itertools
import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.errors import ConfigError
from rig.protocol import limits as bounds
from rig.protocol.check import Limits, check_record, check_velocity, check_vibration
from rig.protocol.model import (
    CHANNELS,
    FAULT_ACTIONS,
    FAULT_KINDS,
    ORDERS,
    RECORD_OFF,
    WIRE,
    FaultPolicy,
    FrequencyResponse,
    Home,
    Interlocks,
    Operator,
    Plateau,
    Prepare,
    Pull,
    Record,
    Step,
    Tare,
    Vibration,
    Wait,
)
from rig.protocol.names import protocol_name_problem, step_name_problem
from rig.protocol.values import parse_intruder, parse_record, parse_vibration
from rig.units import to_si
from rig.yamlsource import Source

Path_ = tuple[Hashable, ...]

TOP_KEYS = ("protocol", "description", "rig", "attended", "seed", "steps", "on_fault",
            "interlocks", "resume", "record")
STEP_KEYS: dict[str, tuple[str, ...]] = {
    "prepare": ("vibration", "duration", "until_plateau", "record", "name"),
    "tare": ("duration", "name"),
    "pull": ("intruder", "velocity", "distance", "duration", "vibration", "return", "settle",
             "record", "name"),
    "sweep": ("over", "repeats", "order", "seed", "each", "name"),
    "frequency_response": ("frequencies", "vibration", "dwell", "record", "name"),
    "wait": ("duration", "vibration", "record", "name"),
    "home": ("name",),
    "operator": ("message", "name"),
}
RECORDING_STEPS = ("prepare", "pull", "frequency_response", "wait")
SWEEP_VARIABLES = {"vibration": ("prepare", "pull", "wait", "frequency_response"),
                   "velocity": ("pull",), "intruder": ("pull",)}
CHANNEL_ALIASES = {"accelerometer": "accel"}
_S = Record("stats", interval_s=1.0)
_SNAP = Record("snapshot", interval_s=60.0, length_s=1.0)
# A preparation lasts hours: one accelerometer second every 10 min shows the vibration
# held (and feeds its interlock) at a tenth of the samples of one a minute.
_SNAP_PREPARE = Record("snapshot", interval_s=600.0, length_s=1.0)
AUTO = Record("auto")
# What each step records unless the protocol says otherwise (docs/protocols.md).
DEFAULT_RECORD: dict[str, dict[str, Record]] = {
    "prepare": {"force": RECORD_OFF, "lid": _S, "accel": _SNAP_PREPARE},
    "pull": {"force": AUTO, "lid": AUTO, "accel": _SNAP},
    "frequency_response": {"force": RECORD_OFF, "lid": RECORD_OFF, "accel": _S},
    "wait": {"force": RECORD_OFF, "lid": _S, "accel": RECORD_OFF},
}
_STAND_IN: dict[str, Any] = {"vibration": Vibration("fraction", 0.0), "velocity": 1e-5,
                             "intruder": WIRE}
_KINDS = {Prepare: "prepare", Tare: "tare", Pull: "pull", FrequencyResponse: "frequency_response",
          Wait: "wait", Home: "home", Operator: "operator"}
DEFAULT_DWELL_S = 2.0
DEFAULT_TARE_S = 1.0
MAX_PROBLEM_CHARS = 400  # a problem quoting a huge value stays one readable line


@dataclass(frozen=True)
class SweepPoint:
    values: Mapping[str, Any]  # variable -> Vibration | float (m/s) | Intruder
    steps: tuple[Step, ...]


@dataclass(frozen=True)
class Sweep:
    number: int  # 1-based among the protocol's sweeps
    variables: tuple[str, ...]
    points: tuple[SweepPoint, ...]  # the product, the last variable varying fastest
    repeats: int
    order: str
    seed: int | None
    where: str
    name: str | None = None


@dataclass(frozen=True)
class Document:
    name: str
    rig: str | None
    attended: bool
    seed: int | None
    items: tuple[Step | Sweep, ...]
    on_fault: FaultPolicy
    interlocks: Interlocks
    reprepare_after_idle_s: float | None
    resume_prepare: str  # 'first' or a step name
    resume_where: str
    resume_after_crash: str | None = None


class Problems:
    """Every problem found, in the order found, without duplicates."""

    def __init__(self, src: Source) -> None:
        self.src = src
        self.items: list[str] = []

    def add(self, path: Sequence[Hashable], message: str) -> None:
        self.raw(f"{self.src.where(path)}: {message}")

    def raw(self, text: str) -> None:
        if len(text) > MAX_PROBLEM_CHARS:
            text = text[:MAX_PROBLEM_CHARS - 3] + "..."
        if text not in self.items:
            self.items.append(text)

    def attempt(self, fn: Callable[[], Any], default: Any = None) -> Any:
        """``fn()``, or ``default`` after recording its ConfigError."""
        try:
            return fn()
        except ConfigError as exc:
            for line in str(exc).splitlines():
                self.raw(line)
            return default


def shown(value: object) -> str:
    """``repr`` of a value for a message, cut to a line (a value can be 1 MiB of YAML)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def suggest(key: object, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown key {key!r}{hint} (known: {', '.join(known)})"


class Parser:
    def __init__(self, data: Any, src: Source, limits: Limits) -> None:
        self.data = data
        self.src = src
        self.p = Problems(src)
        self.limits = limits
        self.record_defaults = {k: dict(v) for k, v in DEFAULT_RECORD.items()}
        self.sweeps = 0
        self.units = 0  # units so far, to refuse a plan too large before it is built

    # -- helpers -------------------------------------------------------------------
    def where(self, path: Path_) -> str:
        return self.src.where(path)

    def keys(self, raw: Mapping[str, Any], known: Sequence[str], path: Path_) -> None:
        for key in raw:
            if key not in known:
                self.p.add((*path, key), suggest(key, known))

    def mapping(self, raw: Any, path: Path_, what: str) -> Mapping[str, Any] | None:
        if raw is None:
            return {}
        if not isinstance(raw, Mapping):
            self.p.add(path, f"{what} must be a mapping, got {shown(raw)}")
            return None
        return raw

    def quantity(self, raw: Any, unit: str, path: Path_, *, positive: bool = True,
                 what: str = "value", maximum: float | None = None) -> float | None:
        number = self.p.attempt(lambda: to_si(raw, unit, where=self.where(path)))
        if number is None:
            return None
        if positive and not number > 0:
            self.p.add(path, f"the {what} must be > 0, got {shown(raw)}")
            return None
        if maximum is not None and abs(number) > maximum:
            self.p.add(path, f"the {what} must be at most {maximum:g} {unit}, got "
                             f"{shown(raw)}")
            return None
        return number

    def duration_value(self, raw: Any, path: Path_, what: str, *,
                       positive: bool = True) -> float | None:
        """A duration: > 0 (or >= 0), at most a year."""
        return self.quantity(raw, "s", path, positive=positive, what=what,
                             maximum=bounds.MAX_DURATION_S)

    def length_value(self, raw: Any, path: Path_, what: str) -> float | None:
        return self.quantity(raw, "m", path, what=what, maximum=bounds.MAX_LENGTH_M)

    def vibration(self, raw: Any, path: Path_) -> Vibration | None:
        v = self.p.attempt(lambda: parse_vibration(raw, self.where(path)))
        if v is not None:
            problem = check_vibration(v, self.limits)
            if problem:
                self.p.add(path, f"{problem} (value {shown(raw)})")
                return None
        return v

    def velocity(self, raw: Any, path: Path_) -> float | None:
        v = self.quantity(raw, "m/s", path, what="velocity")
        if v is not None:
            problem = check_velocity(v, self.limits)
            if problem:
                self.p.add(path, f"{problem} (value {shown(raw)})")
                return None
        return v

    def boolean(self, raw: Any, path: Path_) -> bool | None:
        if not isinstance(raw, bool):
            self.p.add(path, f"must be true or false, got {shown(raw)}")
            return None
        return raw

    def integer(self, raw: Any, path: Path_, minimum: int, maximum: int) -> int | None:
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < minimum:
            self.p.add(path, f"must be an integer >= {minimum}, got {shown(raw)}")
            return None
        if raw > maximum:
            self.p.add(path, f"must be an integer <= {maximum}, got {shown(raw)}")
            return None
        return raw

    def name(self, raw: Any, path: Path_) -> str | None:
        """A step's or a sweep's ``name``, checked (it goes into ids and HDF5 groups)."""
        if raw is None:
            return None
        if not isinstance(raw, str):
            self.p.add(path, f"must be a text, got {shown(raw)}")
            return None
        problem = step_name_problem(raw)
        if problem:
            self.p.add(path, f"{problem}; got {shown(raw)}")
            return None
        return raw

    def records(self, raw: Any, path: Path_) -> dict[str, Record] | None:
        raw = self.mapping(raw, path, "record")
        if raw is None:
            return None
        out: dict[str, Record] = {}
        for key, value in raw.items():
            channel = CHANNEL_ALIASES.get(key, key)
            if channel not in CHANNELS:
                self.p.add((*path, key), suggest(key, [*CHANNELS, *CHANNEL_ALIASES]))
                continue
            where = self.where((*path, key))
            r = self.p.attempt(lambda v=value, w=where: parse_record(v, w))
            if r is None:
                continue
            problem = check_record(channel, r, self.limits)
            if problem:
                self.p.add((*path, key), f"{problem} (value {shown(value)})")
                continue
            out[channel] = r
        return out

    # -- top level -----------------------------------------------------------------
    def document(self) -> Document:
        data = self.data
        if not isinstance(data, Mapping):
            self.p.add((), "a protocol must be a mapping with at least 'protocol' and 'steps'")
            data = {}
        self.keys(data, TOP_KEYS, ())
        name = data.get("protocol")
        if not isinstance(name, str) or not name.strip():
            self.p.add(("protocol",), f"the protocol needs a name, e.g. 'protocol: demo', "
                                      f"got {shown(name)}")
            name = "unnamed"
        elif protocol_name_problem(name):
            self.p.add(("protocol",), f"{protocol_name_problem(name)}; got {shown(name)}")
            name = "unnamed"
        rig = data.get("rig")
        if rig is not None and not isinstance(rig, str):
            self.p.add(("rig",), f"must be a path to a rig config, got {shown(rig)}")
            rig = None
        attended = False
        if "attended" in data:
            attended = bool(self.boolean(data["attended"], ("attended",)))
        seed = None
        if data.get("seed") is not None:
            seed = self.integer(data["seed"], ("seed",), 0, bounds.MAX_SEED)
        if "record" in data:
            self.top_records(data["record"])
        on_fault = self.on_fault(data.get("on_fault"))
        interlocks = self.interlocks(data.get("interlocks"))
        idle, prepare, after_crash = self.resume(data.get("resume"))
        steps = data.get("steps")
        items: list[Step | Sweep] = []
        if not isinstance(steps, list) or not steps:
            self.p.add(("steps",), f"steps must be a non-empty list, got {shown(steps)}")
        else:
            for i, raw in enumerate(steps):
                if not _is_sweep(raw):
                    self.units += 1
                    if self.units == bounds.MAX_UNITS + 1:
                        self.p.add(("steps", i), f"more than the {bounds.MAX_UNITS} units a "
                                                 "protocol may have")
                item = self.step(raw, ("steps", i), top=True)
                if item is not None:
                    items.append(item)
        return Document(name, rig, attended, seed, tuple(items), on_fault, interlocks, idle,
                        prepare, self.where(("resume", "prepare")), after_crash)

    def top_records(self, raw: Any) -> None:
        raw = self.mapping(raw, ("record",), "record")
        if raw is None:
            return
        for kind, value in raw.items():
            if kind not in RECORDING_STEPS:
                self.p.add(("record", kind), suggest(kind, RECORDING_STEPS))
                continue
            got = self.records(value, ("record", kind))
            if got:
                self.record_defaults[kind].update(got)

    def on_fault(self, raw: Any) -> FaultPolicy:
        raw = self.mapping(raw, ("on_fault",), "on_fault")
        by_kind: dict[str, Any] = {}
        default, retries = "abort", 1
        for key, value in (raw or {}).items():
            path = ("on_fault", key)
            if key == "retries":
                retries = self.integer(value, path, 1, bounds.MAX_RETRIES) or 1
                continue
            if key not in (*FAULT_KINDS, "default"):
                self.p.add(path, suggest(key, [*FAULT_KINDS, "default", "retries"]))
                continue
            if value not in FAULT_ACTIONS:
                close = difflib.get_close_matches(str(value), FAULT_ACTIONS, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                self.p.add(path, f"unknown action {value!r}{hint} "
                                 f"(known: {', '.join(FAULT_ACTIONS)})")
                continue
            if key == "default":
                default = value
            else:
                by_kind[key] = value
        return FaultPolicy(by_kind, default, retries)

    def interlocks(self, raw: Any) -> Interlocks:
        raw = self.mapping(raw, ("interlocks",), "interlocks")
        if not raw:
            return Interlocks()
        self.keys(raw, ("accel_rms", "lid_jump", "settle", "hysteresis"), ("interlocks",))
        lo = hi = jump = None
        settle, hysteresis = Interlocks.settle_s, Interlocks.hysteresis
        band = raw.get("accel_rms")
        if band is not None:
            path = ("interlocks", "accel_rms")
            band = self.mapping(band, path, "accel_rms (a band {min: 0.25 g, max: 0.45 g})")
            if band is not None:
                self.keys(band, ("min", "max"), path)
                if "min" in band:
                    lo = self.quantity(band["min"], "m/s**2", (*path, "min"), positive=False,
                                       what="min", maximum=bounds.MAX_ACCEL_M_S2)
                if "max" in band:
                    hi = self.quantity(band["max"], "m/s**2", (*path, "max"), what="max",
                                       maximum=bounds.MAX_ACCEL_M_S2)
                if lo is not None and hi is not None and not lo < hi:
                    self.p.add(path, f"min must be below max, got {dict(band)!r}")
        if "lid_jump" in raw:
            jump = self.length_value(raw["lid_jump"], ("interlocks", "lid_jump"), "lid jump")
        if "settle" in raw:
            settle = self.duration_value(raw["settle"], ("interlocks", "settle"),
                                         "settle time", positive=False)
            if settle is not None and settle < 0:
                self.p.add(("interlocks", "settle"), f"must be >= 0, got {raw['settle']!r}")
                settle = None
            settle = Interlocks.settle_s if settle is None else settle
        if "hysteresis" in raw:
            h = self.quantity(raw["hysteresis"], "", ("interlocks", "hysteresis"),
                              positive=False)
            if h is not None and not 0 <= h < 1:
                self.p.add(("interlocks", "hysteresis"),
                           f"must be in 0 .. 100 %, got {raw['hysteresis']!r}")
            elif h is not None:
                hysteresis = h
        return Interlocks(lo, hi, jump, settle, hysteresis)

    def resume(self, raw: Any) -> tuple[float | None, str, str | None]:
        raw = self.mapping(raw, ("resume",), "resume")
        if not raw:
            return None, "first", None
        self.keys(raw, ("reprepare_after_idle", "prepare", "after_crash"), ("resume",))
        after_crash = raw.get("after_crash")
        if after_crash is not None and after_crash not in ("resume", "wait"):
            self.p.add(("resume", "after_crash"), f"must be 'resume' or 'wait', got "
                                                  f"{after_crash!r}")
            after_crash = None
        idle = None
        if raw.get("reprepare_after_idle") is not None:
            idle = self.duration_value(raw["reprepare_after_idle"],
                                       ("resume", "reprepare_after_idle"), "idle time")
        prepare = raw.get("prepare", "first")
        if not isinstance(prepare, str) or not prepare:
            self.p.add(("resume", "prepare"), f"must be 'first' or the name of a prepare "
                                              f"step, got {prepare!r}")
            prepare = "first"
        return idle, prepare, after_crash

    # -- steps ---------------------------------------------------------------------
    def split(self, raw: Any, path: Path_) -> tuple[str, Any] | None:
        """``- pull: {...}`` -> ("pull", {...}); ``- tare`` -> ("tare", {})."""
        if isinstance(raw, str):
            kind, body = raw, {}
        elif isinstance(raw, Mapping) and len(raw) == 1:
            (kind, body), = raw.items()
        else:
            self.p.add(path, "a step is a mapping with one key, the step's kind "
                             f"({', '.join(STEP_KEYS)}), e.g. '- tare: {{}}'; got {shown(raw)}")
            return None
        if kind not in STEP_KEYS:
            close = difflib.get_close_matches(str(kind), list(STEP_KEYS), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            self.p.add(path, f"unknown step {kind!r}{hint} (known: {', '.join(STEP_KEYS)})")
            return None
        if kind == "operator" and isinstance(body, str):
            body = {"message": body}
        body = self.mapping(body, (*path, kind), f"the {kind} step")
        if body is None:
            return None
        self.keys(body, STEP_KEYS[kind], (*path, kind))
        return kind, body

    def step(self, raw: Any, path: Path_, *, top: bool) -> Step | Sweep | None:
        split = self.split(raw, path)
        if split is None:
            return None
        kind, body = split
        if kind == "sweep":
            if not top:
                self.p.add(path, "a sweep cannot be nested inside another sweep's each")
                return None
            return self.sweep(body, (*path, kind))
        return self.build(kind, body, (*path, kind), {})

    def build(self, kind: str, body: Mapping[str, Any], path: Path_,
              fill: Mapping[str, Any]) -> Step | None:
        """One step; ``fill`` holds sweep values for the parameters the step leaves out."""
        ok = [True]
        where = self.where(path)
        name = self.name(body.get("name"), (*path, "name"))

        def need(key: str, value: Any) -> Any:
            if value is None:
                ok[0] = False
            return value

        def missing(key: str, hint: str) -> None:
            self.p.add(path, f"{kind} needs '{key}' ({hint})")
            ok[0] = False

        def duration(key: str, *, default: float | None = None, allow_zero: bool = False):
            if key not in body:
                return default
            v = self.duration_value(body[key], (*path, key), key, positive=not allow_zero)
            if v is not None and v < 0:
                self.p.add((*path, key), f"the {key} must be >= 0, got {body[key]!r}")
                v = None
            return need(key, v)

        def vibration(required: bool):
            if "vibration" in body:
                return need("vibration", self.vibration(body["vibration"],
                                                        (*path, "vibration")))
            if "vibration" in fill:
                return fill["vibration"]
            if required:
                missing("vibration", "e.g. 100 %, 3 Vpp or 0.2 g, here or in a sweep")
            return None

        def record() -> dict[str, Record]:
            merged = dict(self.record_defaults[kind])
            if "record" in body:
                got = self.records(body["record"], (*path, "record"))
                if got is None:
                    ok[0] = False
                else:
                    merged.update(got)
            return merged

        if kind == "prepare":
            vib = vibration(True)
            dur = duration("duration")
            if "duration" not in body:
                missing("duration", "e.g. 4 h")
            plateau = self.plateau(body.get("until_plateau"), (*path, "until_plateau"), ok)
            rec = record()
            if ok[0]:
                return Prepare(vib, dur, plateau, rec, where, name)
            return None
        if kind == "tare":
            dur = duration("duration", default=DEFAULT_TARE_S)
            return Tare(dur, where, name) if ok[0] else None
        if kind == "pull":
            return self.pull(body, path, fill, vibration(True), duration, record, ok, name)
        if kind == "frequency_response":
            freqs = self.frequencies(body.get("frequencies"), (*path, "frequencies"))
            if freqs is None:
                ok[0] = False
            vib = vibration(False)
            vib = Vibration("fraction", 1.0) if vib is None and ok[0] else vib
            dwell = duration("dwell", default=DEFAULT_DWELL_S)
            if freqs is not None and dwell is not None \
                    and len(freqs) * dwell > bounds.MAX_DURATION_S:
                self.p.add((*path, "dwell"), f"{len(freqs)} frequencies x {dwell:g} s take "
                           f"longer than a year ({bounds.MAX_DURATION_S:g} s)")
                ok[0] = False
            rec = record()
            if ok[0]:
                return FrequencyResponse(freqs, vib, dwell, rec, where, name)
            return None
        if kind == "wait":
            dur = duration("duration")
            if "duration" not in body:
                missing("duration", "e.g. 10 min")
            vib = vibration(False)
            rec = record()
            return Wait(dur, vib, where, rec, name) if ok[0] else None
        if kind == "home":
            return Home(where, name)
        message = body.get("message")
        if not isinstance(message, str) or not message.strip():
            self.p.add((*path, "message"), f"an operator step needs a message, got "
                                           f"{shown(message)}")
            return None
        return Operator(message.strip(), where, name)

    def pull(self, body, path, fill, vib, duration, record, ok, name) -> Pull | None:
        if "intruder" in body:
            intruder = self.p.attempt(
                lambda: parse_intruder(body["intruder"], self.where((*path, "intruder"))))
            ok[0] = ok[0] and intruder is not None
        else:
            intruder = fill.get("intruder", WIRE)
        if "velocity" in body:
            velocity = self.velocity(body["velocity"], (*path, "velocity"))
            ok[0] = ok[0] and velocity is not None
        elif "velocity" in fill:
            velocity = fill["velocity"]
        else:
            self.p.add(path, "pull needs 'velocity' (e.g. 33 um/s), here or in a sweep")
            velocity, ok[0] = None, False
        distance = pull_duration = None
        if ("distance" in body) == ("duration" in body):
            self.p.add(path, "pull needs exactly one of 'distance' (e.g. 20 mm) and "
                             "'duration' (e.g. 10 min)")
            ok[0] = False
        elif "distance" in body:
            distance = self.length_value(body["distance"], (*path, "distance"), "distance")
            ok[0] = ok[0] and distance is not None
        else:
            pull_duration = duration("duration")
        back = False
        if "return" in body:
            back = self.boolean(body["return"], (*path, "return"))
            ok[0] = ok[0] and back is not None
        settle = duration("settle", default=0.0, allow_zero=True)
        rec = record()
        if not ok[0]:
            return None
        return Pull(intruder, velocity, distance, pull_duration, vib, bool(back), settle, rec,
                    self.where(path), name)

    def plateau(self, raw: Any, path: Path_, ok: list[bool]) -> Plateau | None:
        if raw is None:
            return None
        raw = self.mapping(raw, path, "until_plateau")
        if raw is None:
            ok[0] = False
            return None
        self.keys(raw, ("window", "tolerance"), path)
        window = tolerance = None
        for key in ("window", "tolerance"):
            if key not in raw:
                self.p.add(path, f"until_plateau needs '{key}' (e.g. window: 10 min, "
                                 "tolerance: 5 um)")
        if "window" in raw:
            window = self.duration_value(raw["window"], (*path, "window"), "window")
        if "tolerance" in raw:
            tolerance = self.length_value(raw["tolerance"], (*path, "tolerance"), "tolerance")
        if window is None or tolerance is None:
            ok[0] = False
            return None
        return Plateau(window, tolerance)

    def frequencies(self, raw: Any, path: Path_) -> tuple[float, ...] | None:
        if raw is None:
            self.p.add(path, "frequency_response needs 'frequencies': a list, or "
                             "{from: 50 Hz, to: 1000 Hz, step: 10 Hz} or {..., points: 40, "
                             "log: true}")
            return None
        if isinstance(raw, list):
            if not raw:
                self.p.add(path, "the list of frequencies is empty")
                return None
            if len(raw) > bounds.MAX_FREQUENCIES:
                self.p.add(path, f"{len(raw)} frequencies, more than the "
                                 f"{bounds.MAX_FREQUENCIES} a frequency_response may step "
                                 "through")
                return None
            out = [self.frequency(f, (*path, i)) for i, f in enumerate(raw)]
            freqs = None if None in out else tuple(out)
        else:
            freqs = self.frequency_range(raw, path)
        if freqs is None:
            return None
        nyquist = self.limits.accel_rate_hz / 2
        if self.limits.known and max(freqs) > nyquist:
            self.p.add(path, f"{max(freqs):g} Hz is above half the accelerometer's rate "
                             f"({nyquist:g} Hz): its rms could not be measured")
            return None
        return freqs

    def frequency(self, raw: Any, path: Path_, what: str = "frequency") -> float | None:
        return self.quantity(raw, "Hz", path, what=what, maximum=bounds.MAX_RATE_HZ)

    def frequency_range(self, raw: Any, path: Path_) -> tuple[float, ...] | None:
        raw = self.mapping(raw, path, "frequencies")
        if raw is None:
            return None
        self.keys(raw, ("from", "to", "step", "points", "log"), path)
        lo = self.frequency(raw.get("from"), (*path, "from"), "from")
        hi = self.frequency(raw.get("to"), (*path, "to"), "to")
        log = bool(self.boolean(raw["log"], (*path, "log"))) if "log" in raw else False
        if ("step" in raw) == ("points" in raw):
            self.p.add(path, "give exactly one of 'step' (e.g. 10 Hz) and 'points' (e.g. 40)")
            return None
        if lo is None or hi is None:
            return None
        if not lo < hi:
            self.p.add(path, f"'from' ({raw['from']!r}) must be below 'to' ({raw['to']!r})")
            return None
        if "points" in raw:
            n = self.integer(raw["points"], (*path, "points"), 2, bounds.MAX_FREQUENCIES)
            if n is None:
                return None
            grid = np.geomspace(lo, hi, n) if log else np.linspace(lo, hi, n)
            return tuple(float(f) for f in grid)
        if log:
            self.p.add((*path, "log"), "log needs 'points', not 'step'")
            return None
        step = self.frequency(raw["step"], (*path, "step"), "step")
        if step is None:
            return None
        intervals = (hi - lo) / step * (1 + 1e-12)  # counted before any list is made
        if not intervals < bounds.MAX_FREQUENCIES:
            self.p.add(path, f"{lo:g} Hz to {hi:g} Hz in steps of {step:g} Hz makes "
                             f"{intervals + 1:.4g} frequencies, more than the "
                             f"{bounds.MAX_FREQUENCIES} a frequency_response may step through")
            return None
        n = int(np.floor(intervals)) + 1
        return tuple(float(lo + k * step) for k in range(n))

    # -- sweeps --------------------------------------------------------------------
    def sweep(self, body: Mapping[str, Any], path: Path_) -> Sweep | None:
        self.sweeps += 1
        number = self.sweeps
        ok = True
        over = self.mapping(body.get("over"), (*path, "over"), "over")
        variables: list[str] = []
        lists: list[list[Any]] = []
        if not over:
            self.p.add((*path, "over"), "a sweep needs 'over', e.g. {velocity: [1 um/s, "
                                        "10 um/s], vibration: [0 %, 100 %]}")
            ok = False
        raw_lists: list[tuple[str, Path_, list[Any]]] = []
        for var, values in (over or {}).items():
            vpath = (*path, "over", var)
            if var not in SWEEP_VARIABLES:
                self.p.add(vpath, suggest(var, list(SWEEP_VARIABLES)))
                ok = False
                continue
            if not isinstance(values, list) or not values:
                self.p.add(vpath, f"must be a non-empty list, got {shown(values)}")
                ok = False
                continue
            raw_lists.append((var, vpath, values))
        repeats = 1
        if "repeats" in body:
            repeats = self.integer(body["repeats"], (*path, "repeats"), 1,
                                   bounds.MAX_REPEATS) or 1
        # Counted from the lists' lengths, before one value is read or one point built.
        n_points = math.prod(len(values) for _, _, values in raw_lists)
        if self.units + n_points * repeats > bounds.MAX_UNITS:
            before = f" ({self.units} before this sweep)" if self.units else ""
            self.p.add(path, f"{n_points} points x {repeats} repeats = "
                             f"{n_points * repeats} units{before}: more than the "
                             f"{bounds.MAX_UNITS} units a protocol may have")
            return None
        self.units += n_points * repeats
        for var, vpath, values in raw_lists:
            parsed = [self.sweep_value(var, v, (*vpath, i)) for i, v in enumerate(values)]
            if any(v is None for v in parsed):
                ok = False
            variables.append(var)
            lists.append(parsed)
        order = body.get("order", "sequential")
        if order not in ORDERS:
            close = difflib.get_close_matches(str(order), ORDERS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            self.p.add((*path, "order"), f"unknown order {order!r}{hint} "
                                         f"(known: {', '.join(ORDERS)})")
            order = "sequential"
        seed = None
        if body.get("seed") is not None:
            seed = self.integer(body["seed"], (*path, "seed"), 0, bounds.MAX_SEED)
        each = body.get("each")
        templates: list[tuple[str, Mapping[str, Any], Path_]] = []
        if not isinstance(each, list) or not each:
            self.p.add((*path, "each"), f"each must be a non-empty list of steps, got "
                                        f"{shown(each)}")
            ok = False
        else:
            for i, raw in enumerate(each):
                spath = (*path, "each", i)
                split = self.split(raw, spath)
                if split is None:
                    ok = False
                elif split[0] == "sweep":
                    self.p.add(spath, "a sweep cannot be nested inside another sweep's each")
                    ok = False
                else:
                    templates.append((split[0], split[1], (*spath, split[0])))
        for var in variables:  # a variable that fills nothing is a typo or a mistake
            if not any(kind in SWEEP_VARIABLES[var] and var not in b
                       for kind, b, _ in templates):
                self.p.add((*path, "over", var), f"the sweep over {var} fills no step of "
                           f"'each' (a {'/'.join(SWEEP_VARIABLES[var])} step without its "
                           f"own '{var}')")
                ok = False
        # Each step of 'each' is read once, with stand-ins for the sweep's values (so that
        # no step is said to miss what the sweep gives it); each point then only sets them.
        stand_in = {var: _STAND_IN[var] for var in (over or {}) if var in _STAND_IN}
        built = [(self.build(kind, b, spath, stand_in), b) for kind, b, spath in templates]
        if not ok or any(step is None for step, _ in built):
            return None
        points = []
        for combo in itertools.product(*lists):
            fill = dict(zip(variables, combo, strict=True))
            steps = tuple(_filled(step, b, fill) for step, b in built)
            points.append(SweepPoint(fill, steps))  # type: ignore[arg-type]
        name = self.name(body.get("name"), (*path, "name"))
        return Sweep(number, tuple(variables), tuple(points), repeats, order, seed,
                     self.where(path), name)

    def sweep_value(self, var: str, raw: Any, path: Path_) -> Any:
        if var == "vibration":
            return self.vibration(raw, path)
        if var == "velocity":
            return self.velocity(raw, path)
        return self.p.attempt(lambda: parse_intruder(raw, self.where(path)))


_FILLED_FIELDS = {"vibration": "vibration", "velocity": "velocity_m_s", "intruder": "intruder"}


def _filled(step: Step, body: Mapping[str, Any], fill: Mapping[str, Any]) -> Step:
    """``step`` (read with stand-ins) with the sweep's values where its body has none."""
    kind = _KINDS[type(step)]
    changes = {_FILLED_FIELDS[var]: value for var, value in fill.items()
               if kind in SWEEP_VARIABLES[var] and var not in body}
    return dataclasses.replace(step, **changes) if changes else step


def _is_sweep(raw: Any) -> bool:
    return isinstance(raw, Mapping) and len(raw) == 1 and "sweep" in raw


def parse_document(data: Any, src: Source, limits: Limits) -> tuple[Document, list[str]]:
    """The parsed document and every problem found (empty when valid)."""
    parser = Parser(data, src, limits)
    doc = parser.document()
    return doc, parser.p.items
