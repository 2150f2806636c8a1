"""``--target "V*: 2 %"``: what error the operator wants, and the cheapest protocol that
buys it among the changes the operator allows.

A target is ``NAME [QUALIFIER]: VALUE``: NAME one of the report's quantities (`NAMES`),
the optional qualifier a part of the forecast's key that picks some of its fits
(``beta [0 %, all velocities]: 0.01``), VALUE a relative error (``2 %``), a bare number
for a dimensionless quantity (``0.01``) or a number with its unit (``0.02 mm/s``). A
target holds for every forecast quantity it names.

The search changes only repeats, pull distance and the number of velocities (log-spaced
over the protocol's own range), each as the operator allows: never the preparation, the
tare, the levels, the order, or anything the model does not know (packing history). It
walks the candidates from the least rig time up: each is first screened with a fifth
of the draws (at least 20) and forecast in full only when no error is more than 25 %
above its target; the first that meets every target in full is the proposal. A
candidate no larger in any knob than one that failed is skipped (more repeats, longer
pulls and more velocities over the same range do not raise the forecast error, up to
the Monte Carlo's own scatter). When even the largest candidate (every allowed knob at
its largest) misses a target, nothing smaller is tried: the target is unreachable.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from rig.config import RigConfig
from rig.errors import ConfigError
from rig.plan.design import Variant, load_variant, log_velocities
from rig.plan.forecast import Forecast, Quantity
from rig.plan.model import MeasurementModel, PlanError
from rig.plan.variations import DISTANCES, Row, evaluate, velocity_range
from rig.protocol.errors import ProtocolError
from rig.units import to_si
from rig.vocabulary.plan import Plan

#: Names a target may use -> (the report's parameter, its SI unit).
NAMES: dict[str, tuple[str, str]] = {
    "v*": ("V*", "m/s"),
    "v* (v -> 0)": ("V* (V -> 0)", "m/s"),
    "beta": ("beta", ""),
    "mu0": ("mu0", ""),
    "beta_est": ("beta_est", ""),
    "slope b": ("slope b", "N/m"),
    "slope": ("slope b", "N/m"),
    "intercept a": ("intercept a", "N"),
    "intercept": ("intercept a", "N"),
    "exponent p": ("exponent p", ""),
    "p": ("exponent p", ""),
    "threshold": ("drive fraction", ""),
    "drive fraction": ("drive fraction", ""),
}

_TARGET = re.compile(r"^\s*(?P<name>[^:\[\]]+?)\s*(?:\[(?P<qual>[^\]]*)\])?\s*:\s*"
                     r"(?P<value>.+?)\s*$")
_NUMBER = re.compile(r"^[+]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")


@dataclass(frozen=True)
class Target:
    text: str
    parameter: str
    qualifier: str | None
    value: float  # relative (0.02) when ``relative``, else absolute in ``unit``
    relative: bool
    unit: str

    def matches(self, q: Quantity) -> bool:
        return q.parameter == self.parameter and (
            self.qualifier is None or self.qualifier.lower() in q.key.lower())

    def error_of(self, q: Quantity) -> float:
        return q.relative if self.relative else q.sd

    def shown(self, err: float) -> str:
        if not math.isfinite(err):
            return "not fitted"
        if self.relative:
            return f"{err * 100:.3g} %"
        if self.unit == "m/s":
            return f"{err * 1e3:.3g} mm/s"
        return f"{err:.3g}" + (f" {self.unit}" if self.unit else "")


def _normal_name(name: str) -> str:
    n = re.sub(r"\s+", " ", name.strip().lower())
    n = re.sub(r"\(\s*v\s*-?>\s*0\s*\)", "(v -> 0)", n)
    return re.sub(r"v\*\s*\(", "v* (", n)


def parse_target(text: str) -> Target:
    """One ``--target`` (see the module doc); PlanError naming the text otherwise."""
    m = _TARGET.match(text or "")
    if not m:
        raise PlanError(f"--target {text!r}: expected 'QUANTITY: ERROR', e.g. 'V*: 2 %' or "
                        "'beta: 0.01'")
    name = _normal_name(m.group("name"))
    if name not in NAMES:
        known = ", ".join(sorted({v[0] for v in NAMES.values()}))
        raise PlanError(f"--target {text!r}: unknown quantity {m.group('name').strip()!r}; "
                        f"the report fits {known}")
    parameter, unit = NAMES[name]
    qual = m.group("qual")
    qual = qual.strip() if qual is not None and qual.strip() else None
    raw = m.group("value").strip()
    if raw.endswith("%"):
        number = raw[:-1].strip()
        if not _NUMBER.match(number):
            raise PlanError(f"--target {text!r}: {raw!r} is not an error: write a positive "
                            "number, e.g. '2 %'")
        value, relative = float(number) / 100.0, True
    elif _NUMBER.match(raw):
        if unit:
            raise PlanError(f"--target {text!r}: {parameter} has a unit ({unit}): write the "
                            f"error with its unit (e.g. '0.02 mm/s' for V*) or as a "
                            "percentage ('2 %')")
        value, relative = float(raw), False
    else:
        if not unit:
            raise PlanError(f"--target {text!r}: {raw!r} is not an error for {parameter} "
                            "(a pure number): write e.g. '0.01' or '5 %'")
        try:
            value = to_si(raw, unit, where=f"--target {text!r}")
        except ConfigError as exc:
            raise PlanError(str(exc)) from None
        relative = False
    if not (math.isfinite(value) and value > 0):
        raise PlanError(f"--target {text!r}: the error must be > 0, got {raw!r}")
    return Target(text, parameter, qual, value, relative, unit)


@dataclass(frozen=True)
class Check:
    target: Target
    error: float  # the worst error among the quantities the target names
    key: str
    met: bool


def check(targets: Sequence[Target], fc: Forecast, *, min_fitted: float = 0.95
          ) -> list[Check]:
    """Each target against a forecast: met when every quantity it names is fitted in at
    least ``min_fitted`` of the draws with an error at or below the target."""
    out = []
    for t in targets:
        qs = [q for q in fc.quantities if t.matches(q)]
        if not qs:
            out.append(Check(t, math.nan, "", False))
            continue
        worst = max(qs, key=lambda q: (q.fitted < min_fitted * q.draws,
                                       t.error_of(q) if math.isfinite(t.error_of(q))
                                       else math.inf))
        err = t.error_of(worst)
        ok = all(q.fitted >= min_fitted * q.draws and t.error_of(q) <= t.value for q in qs)
        out.append(Check(t, err if worst.fitted >= min_fitted * worst.draws else math.nan,
                         worst.key, ok))
    return out


@dataclass(frozen=True)
class Search:
    best: Row | None  # the cheapest candidate meeting every target (None: none does)
    checks: list[Check]  # of the best, or of the largest candidate when none met
    largest: Row  # the candidate with every allowed knob at its largest
    tried: int
    skipped: int


ALLOWED = ("repeats", "distance", "velocities")


def _loosened(t: Target, factor: float) -> Target:
    return Target(t.text, t.parameter, t.qualifier, t.value * factor, t.relative, t.unit)


def search(plan: Plan, model: MeasurementModel, targets: Sequence[Target],
           rig: RigConfig | None, *, allowed: Sequence[str] = ALLOWED, draws: int = 200,
           seed: int = 0, max_repeats: int = 6,
           progress: Callable[[str], None] | None = None) -> Search:
    """The cheapest allowed protocol meeting every target (see the module doc)."""
    lo, hi, nv = velocity_range(plan)
    reps: list[int | None] = list(range(1, max_repeats + 1)) if "repeats" in allowed else [None]
    dists = list(DISTANCES) if "distance" in allowed else [1.0]
    vels: list[int | None] = [None]
    if "velocities" in allowed and nv > 1:
        vels += [n for n in (2, 3, 4, 5, 6, 8, 10, 12, 16) if n != nv] + [nv]
    cands = []
    for r, f, n in itertools.product(reps, dists, vels):
        v = Variant(repeats=r, distance_factor=f,
                    velocities=None if n is None else log_velocities(lo, hi, n))
        try:
            p = load_variant(plan, v, rig)
        except ProtocolError:
            continue
        cands.append((p.estimated_s, r or 0, f, n, v))
    if not cands:
        raise PlanError(f"{plan.path}: no allowed variant of the protocol is valid")
    cands.sort(key=lambda c: c[0])
    failed: list[tuple[int, float, int | None]] = []
    tried = skipped = screened = 0
    best: Row | None = None
    best_checks: list[Check] = []

    def dominated(r: int, f: float, n: int | None) -> bool:
        return any(r <= fr and f <= ff and (n == fn or (n is not None and fn is not None
                                                        and n <= fn))
                   for fr, ff, fn in failed)

    top = max(cands, key=lambda c: (c[1], c[2], c[3] or 0))
    largest = evaluate(plan, top[4], model, rig, draws=draws, seed=seed, family="target",
                       setting=top[4].describe())
    assert largest.forecast is not None
    if not all(c.met for c in check(targets, largest.forecast)):
        # every knob at its largest misses: no smaller candidate meets it either
        return Search(None, check(targets, largest.forecast), largest, 1, len(cands) - 1)
    screen = max(draws // 5, 20)
    for seconds, r, f, n, v in cands:
        if dominated(r, f, n):
            skipped += 1
            continue
        # screening with fewer draws: a candidate clearly short of a target (its error
        # 25 % above it, beyond the screen's own scatter) is not forecast in full
        if screen < draws:
            quick = evaluate(plan, v, model, rig, draws=screen, seed=seed)
            assert quick.forecast is not None
            if not all(c.met for c in check([_loosened(t, 1.25) for t in targets],
                                             quick.forecast)):
                failed.append((r, f, n))
                screened += 1
                continue
        row = evaluate(plan, v, model, rig, draws=draws, seed=seed, family="target",
                       setting=v.describe())
        tried += 1
        assert row.forecast is not None
        checks = check(targets, row.forecast)
        ok = all(c.met for c in checks)
        if progress is not None:
            progress(f"candidate {tried}: {v.describe()}, {seconds / 3600:.1f} h: "
                     + ("meets every target" if ok else "misses"))
        if ok:
            best, best_checks = row, checks
            break
        failed.append((r, f, n))
    if best is None:  # the Monte Carlo's scatter: the largest met, no cheaper one did
        best, best_checks = largest, check(targets, largest.forecast)
    return Search(best, best_checks, largest, tried + 1, skipped + screened)
