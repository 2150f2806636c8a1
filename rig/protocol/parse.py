"""Protocol YAML -> a parsed document, collecting every problem with its file:line key.

A problem never stops the parse: each is recorded and the parse goes on with what it
can read, so that ``rig validate`` lists them all at once. The document's structure
(top level, sweeps, on_fault, interlocks, resume) is read here; each step's body is read
by its kind (`rig.steps`, through the registry) with a `StepBody`: this parser's
readers, with paths below the step's.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import itertools
import math
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rig.errors import ConfigError
from rig.protocol.check import check_record, check_velocity, check_vibration
from rig.protocol.names import protocol_name_problem, step_name_problem
from rig.steps import registry
from rig.steps.base import SWEEP_VARIABLES as SWEEP_VARIABLE_NAMES
from rig.steps.base import At, StepKind
from rig.units import to_si
from rig.vocabulary import bounds
from rig.vocabulary.faults import FAULT_ACTIONS, FAULT_KINDS, FaultPolicy, Interlocks
from rig.vocabulary.plan import ORDERS, Step
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    CHANNELS,
    WIRE,
    Intruder,
    Record,
    Vibration,
    parse_intruder,
    parse_record,
    parse_vibration,
    shown,
)
from rig.yamlsource import Source

Path_ = tuple[Hashable, ...]

TOP_KEYS = ("protocol", "description", "rig", "attended", "seed", "steps", "on_fault",
            "interlocks", "resume", "record")
SWEEP_KEYS = ("over", "repeats", "order", "seed", "each", "name")
CHANNEL_ALIASES = {"accelerometer": "accel"}
_STAND_IN: dict[str, Any] = {"vibration": Vibration("fraction", 0.0), "velocity": 1e-5,
                             "intruder": WIRE}
MAX_PROBLEM_CHARS = 400  # a problem quoting a huge value stays one readable line


def step_keys() -> dict[str, tuple[str, ...]]:
    """The words a step may start with and the keys of each: the registered kinds, and
    ``sweep`` listed after ``pull`` (as the language has always listed it)."""
    out: dict[str, tuple[str, ...]] = {}
    for kind in registry.kinds():
        out[kind.name] = kind.keys
        if kind.name == "pull":
            out["sweep"] = SWEEP_KEYS
    out.setdefault("sweep", SWEEP_KEYS)
    return out


def sweep_variables() -> dict[str, tuple[str, ...]]:
    """Each sweep variable -> the kinds it fills."""
    return {var: tuple(k.name for k in registry.kinds() if var in k.sweep_fields)
            for var in SWEEP_VARIABLE_NAMES}


#: The built-in kinds' keys as they were registered at import (see `step_keys`).
STEP_KEYS = step_keys()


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


def suggest(key: object, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.5)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown key {key!r}{hint} (known: {', '.join(known)})"


class Parser:
    def __init__(self, data: Any, src: Source, limits: RigLimits) -> None:
        self.data = data
        self.src = src
        self.p = Problems(src)
        self.limits = limits
        # What each recording kind stores unless a step says otherwise (the kinds'
        # defaults, as the protocol's top-level 'record' changes them).
        self.record_defaults = {k.name: dict(k.default_record) for k in registry.kinds()
                                if k.default_record is not None}
        self.step_keys = step_keys()
        self.sweep_variables = sweep_variables()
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
            r = self.p.attempt(functools.partial(parse_record, value, where))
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
            if kind not in self.record_defaults:
                self.p.add(("record", kind), suggest(kind, list(self.record_defaults)))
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
        known = self.step_keys
        body: Any
        if isinstance(raw, str):
            kind, body = raw, {}
        elif isinstance(raw, Mapping) and len(raw) == 1:
            (kind, body), = raw.items()
        else:
            self.p.add(path, "a step is a mapping with one key, the step's kind "
                             f"({', '.join(known)}), e.g. '- tare: {{}}'; got {shown(raw)}")
            return None
        if kind not in known:
            close = difflib.get_close_matches(str(kind), list(known), n=1, cutoff=0.5)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            self.p.add(path, f"unknown step {kind!r}{hint} (known: {', '.join(known)})")
            return None
        step_kind = registry.kind_named(kind)
        if step_kind is not None and step_kind.text_key and isinstance(body, str):
            body = {step_kind.text_key: body}
        body = self.mapping(body, (*path, kind), f"the {kind} step")
        if body is None:
            return None
        self.keys(body, known[kind], (*path, kind))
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
        step_kind = registry.kind_named(kind)
        if step_kind is None:  # split() lets only known words through
            raise ConfigError(f"{self.where(path)}: no step kind {kind!r}")
        name = self.name(body.get("name"), (*path, "name"))
        reader = StepBody(self, step_kind, body, path, fill, name)
        step = step_kind.parse(reader)
        return step if reader.ok else None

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
            if var not in self.sweep_variables:
                self.p.add(vpath, suggest(var, list(self.sweep_variables)))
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
            fills = self.sweep_variables[var]
            if not any(kind in fills and var not in b for kind, b, _ in templates):
                self.p.add((*path, "over", var), f"the sweep over {var} fills no step of "
                           f"'each' (a {'/'.join(fills)} step without its own '{var}')")
                ok = False
        # Each step of 'each' is read once, with stand-ins for the sweep's values (so that
        # no step is said to miss what the sweep gives it); each point then only sets them.
        stand_in = {var: _STAND_IN[var] for var in (over or {}) if var in _STAND_IN}
        built = [(self.build(kind, b, spath, stand_in), b) for kind, b, spath in templates]
        templates_built = [(step, b) for step, b in built if step is not None]
        if not ok or len(templates_built) != len(built):
            return None
        points = []
        for combo in itertools.product(*lists):
            fill = dict(zip(variables, combo, strict=True))
            steps = tuple(_filled(step, b, fill) for step, b in templates_built)
            points.append(SweepPoint(fill, steps))
        name = self.name(body.get("name"), (*path, "name"))
        return Sweep(number, tuple(variables), tuple(points), repeats, order, seed,
                     self.where(path), name)

    def sweep_value(self, var: str, raw: Any, path: Path_) -> Vibration | float | Intruder | None:
        if var == "vibration":
            return self.vibration(raw, path)
        if var == "velocity":
            return self.velocity(raw, path)
        return self.p.attempt(lambda: parse_intruder(raw, self.where(path)))


class StepBody:
    """One step's body as its kind reads it (`rig.steps.base.StepReader`): the parser's
    readers with paths below the step's, every problem recorded in the parser's list."""

    def __init__(self, parser: Parser, kind: StepKind[Any], body: Mapping[str, Any],
                 path: Path_, fill: Mapping[str, Any], name: str | None) -> None:
        self._parser = parser
        self._p = parser.p
        self._path = path
        self._ok = True
        self.kind = kind.name
        self.body = body
        self.where = parser.where(path)
        self.name = name
        self.fill = fill
        self.limits = parser.limits

    @property
    def ok(self) -> bool:
        return self._ok

    def fail(self) -> None:
        self._ok = False

    def _at(self, at: Iterable[Hashable]) -> Path_:
        return (*self._path, *at)

    def add(self, message: str, *at: Hashable) -> None:
        self._p.add(self._at(at), message)

    def _need(self, value: Any) -> Any:
        if value is None:
            self._ok = False
        return value

    def missing(self, key: str, hint: str) -> None:
        self.add(f"{self.kind} needs '{key}' ({hint})")
        self._ok = False

    def duration(self, key: str, *, default: float | None = None,
                 allow_zero: bool = False) -> float | None:
        if key not in self.body:
            return default
        raw = self.body[key]
        v = self._parser.duration_value(raw, self._at((key,)), key, positive=not allow_zero)
        if v is not None and v < 0:
            self.add(f"the {key} must be >= 0, got {raw!r}", key)
            v = None
        return self._need(v)

    def vibration(self, *, required: bool) -> Vibration | None:
        if "vibration" in self.body:
            return self._need(self._parser.vibration(self.body["vibration"],
                                                     self._at(("vibration",))))
        if "vibration" in self.fill:
            return self.fill["vibration"]  # type: ignore[no-any-return]
        if required:
            self.missing("vibration", "e.g. 100 %, 3 Vpp or 0.2 g, here or in a sweep")
        return None

    def record(self) -> dict[str, Record]:
        merged = dict(self._parser.record_defaults[self.kind])
        if "record" in self.body:
            got = self._parser.records(self.body["record"], self._at(("record",)))
            if got is None:
                self._ok = False
            else:
                merged.update(got)
        return merged

    def attempt(self, read: Callable[[str], Any], *at: Hashable) -> Any:
        where = self._parser.where(self._at(at))
        return self._p.attempt(lambda: read(where))

    def quantity(self, raw: Any, unit: str, at: At, *, positive: bool = True,
                 what: str = "value", maximum: float | None = None) -> float | None:
        return self._parser.quantity(raw, unit, self._at(at), positive=positive, what=what,
                                     maximum=maximum)

    def duration_value(self, raw: Any, at: At, what: str, *,
                       positive: bool = True) -> float | None:
        return self._parser.duration_value(raw, self._at(at), what, positive=positive)

    def length(self, raw: Any, at: At, what: str) -> float | None:
        return self._parser.length_value(raw, self._at(at), what)

    def velocity(self, raw: Any, at: At) -> float | None:
        return self._parser.velocity(raw, self._at(at))

    def intruder(self, raw: Any, at: At) -> Intruder | None:
        return self.attempt(lambda where: parse_intruder(raw, where), *at)  # type: ignore[no-any-return]

    def boolean(self, raw: Any, at: At) -> bool | None:
        return self._parser.boolean(raw, self._at(at))

    def integer(self, raw: Any, at: At, minimum: int, maximum: int) -> int | None:
        return self._parser.integer(raw, self._at(at), minimum, maximum)

    def mapping(self, raw: Any, at: At, what: str) -> Mapping[str, Any] | None:
        return self._parser.mapping(raw, self._at(at), what)

    def keys(self, raw: Mapping[str, Any], known: Iterable[str], at: At) -> None:
        self._parser.keys(raw, list(known), self._at(at))


def _filled(step: Step, body: Mapping[str, Any], fill: Mapping[str, Any]) -> Step:
    """``step`` (read with stand-ins) with the sweep's values where its body has none."""
    fields = registry.kind_of(step).sweep_fields
    changes = {fields[var]: value for var, value in fill.items()
               if var in fields and var not in body}
    return dataclasses.replace(step, **changes) if changes else step  # type: ignore[type-var]


def _is_sweep(raw: Any) -> bool:
    return isinstance(raw, Mapping) and len(raw) == 1 and "sweep" in raw


def parse_document(data: Any, src: Source, limits: RigLimits) -> tuple[Document, list[str]]:
    """The parsed document and every problem found (empty when valid)."""
    parser = Parser(data, src, limits)
    doc = parser.document()
    return doc, parser.p.items
