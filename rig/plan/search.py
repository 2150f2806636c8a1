"""The cheapest allowed protocol that meets every ``--target``: a search per knob and per
vibration level instead of over the whole product of the knobs.

The knobs (``--allow``): ``repeats`` (1 .. max), ``velocities`` (which velocities each
sweep pulls at: log-even subsets of the protocol's own, or more log-spaced over its
range), ``per-level`` (repeats and velocities chosen for each vibration level apart, the
sweep then split per level: `rig.plan.levels`), ``ends`` (ends-weighted repeats: the
slowest and the fastest velocity of a set pulled r times, those between them r_mid
times, ``MID_REPEATS``; the sweep then split into its ends and its interior; needs
``repeats``), ``distance`` (a factor on every pull). Never changed: the preparation,
the tare, the levels themselves, the sweep's order keyword and seed, the fault
policies, the interlocks, and what the model does not know.

1. Reachable? Every allowed knob at its largest; when that misses a target, nothing
   smaller is tried (exit 1 with the best reachable error).
2. Distance, on the protocol as written: the shortest pull (never longer than written)
   whose screened forecast errors stay within 5 % of those at the protocol's own
   distance (common random numbers make the comparison exact up to the design): the
   distance only moves the within-pull noise and the overshoot's leftover, which the run
   scatter dwarfs.
3. Per group of levels (each level when ``per-level`` is allowed, else all together),
   one after the other: the fits of one level (V* at the top level, beta and
   mu_eff(V0) at each) read only that level's points, so a group is forecast with the
   groups not searched yet as written and only its own targets checked.
   a. Screen: every candidate (velocity set; with ``ends``, also each set of 3 or more
      velocities in reach ends-weighted) once, with a tenth of the draws, at a
      reference number of repeats; its worst error / target ratio r over the targets of
      this group's fits gives the repeats it needs, ``ceil(R_ref r^2)`` (the errors fall
      as 1/sqrt(repeats) when the run scatter sets them). A screened sd is uncertain by
      1/sqrt(2 (n - 1)) (16 % at 20 draws): the candidate's optimistic rig time takes r
      that much smaller (``Z_SCREEN`` standard errors). A set whose mean moved beyond
      the "same estimand" check by more than 3 standard errors is dropped here.
   b. Branch and bound: in the order of the optimistic rig time, each candidate is
      refined (a quarter of the draws), then verified in full while its refined
      optimistic rig time is below the cheapest verified so far; the search stops at
      the first candidate whose screened optimistic rig time is not. Only verified rig
      times bound the search: a screen's unlucky draws (an error 20 % too large asks
      for 1.4x the repeats) no longer hide the cheapest set, and there is no fixed
      number of sets verified (the old top-8 cut).
   c. Verify: the full forecast at the refined need gives r in full draws; while the
      law leaves one repeat fewer within ``LAW_SLACK`` of meeting, it is tried; a miss
      tries ``ceil(need r^2)`` and one more, while cheaper than the best so far.
4. The combination is forecast in full; should a target miss by the Monte Carlo's
   scatter, the repeats of its group go up by one until it meets.

A candidate meets the targets when each targeted quantity is fitted in 95 % of the draws
with an error at or below its target, and its mean lies within the target error of the
protocol's own mean (a set that reads the curved regime as linear buys a small error on
another quantity: that is not the same V*).

For paper-wire (2 levels, 8 velocities, 87 sets each, 120-130 candidates with the ends
variants) about 250 screens, 60 refinements and 40 full forecasts, where the product of
the per-level knobs would be millions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

from rig.config import RigConfig
from rig.plan.design import PullSpec, Variant, design, load_variant, log_velocities
from rig.plan.forecast import Forecast, Quantity, forecast
from rig.plan.levels import LevelChoice
from rig.plan.model import MeasurementModel
from rig.plan.target import Check, Target, check
from rig.plan.variations import Row
from rig.protocol.errors import ProtocolError
from rig.vocabulary.plan import Plan

ALLOWED = ("repeats", "distance", "velocities", "per-level", "ends")
DISTANCES = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
MORE_VELOCITIES = (10, 12, 16)  # log-spaced over the range, beyond the protocol's own
DISTANCE_SLACK = 1.05  # a shorter pull may cost at most this factor on an error
#: the interior repeats an ends-weighted candidate is screened with: two, so that one
#: interior pull that is not steady does not lose the law's fit (with one, 1 of the 12
#: campaigns of paper-wire's proposal lost beta at 0 %; the model cannot see it: it takes
#: a pull kind as always or never steady)
MID_REPEATS = (2,)
LAW_SLACK = 1.05  # a full forecast's error that the law puts this close to a target may meet
Z_SCREEN = 1.0  # standard errors of a screened error the optimistic/pessimistic bounds take


@dataclass(frozen=True)
class Search:
    best: Row | None  # the cheapest candidate meeting every target (None: none does)
    checks: list[Check]  # of the best, or of the largest candidate when none met
    largest: Row  # the candidate with every allowed knob at its largest
    tried: int  # forecasts in full
    skipped: int  # screened (a tenth of the draws) and not forecast in full
    given_up: tuple[str, ...] = ()  # fits the protocol makes that the proposal does not


@dataclass(frozen=True)
class _Group:
    levels: tuple[str, ...]
    grid: tuple[float, ...]  # the protocol's velocities at these levels (m/s)
    repeats: int  # the protocol's


def _groups(specs: Sequence[PullSpec], apart: bool) -> list[_Group]:
    order: dict[str, tuple[float, list[float], int]] = {}
    for s in specs:
        drive, vs, r = order.setdefault(s.vibration, (s.drive.value, [], 0))
        vs.append(s.velocity_m_s)
        order[s.vibration] = (drive, vs, max(r, s.repeats))
    levels = sorted(order, key=lambda k: order[k][0])

    def grid(names: Sequence[str]) -> tuple[float, ...]:
        return tuple(sorted({round(v, 12) for n in names for v in order[n][1]}))

    if apart:
        return [_Group((n,), grid([n]), order[n][2]) for n in levels]
    return [_Group(tuple(levels), grid(levels), max(order[n][2] for n in levels))]


def velocity_sets(grid: Sequence[float]) -> list[tuple[float, ...]]:
    """Log-even subsets of ``grid`` (both ends of every window of it, n of its points
    between), then more velocities log-spaced over its range: the candidates of a
    group, the protocol's own set among them."""
    g = sorted(grid)
    out: dict[tuple[float, ...], None] = {}
    m = len(g)
    for i in range(m):
        for j in range(i + 1, m):
            span = j - i
            for n in range(2, span + 2):
                idx = sorted({i + round(k * span / (n - 1)) for k in range(n)})
                out[tuple(g[k] for k in idx)] = None
    if m >= 2:
        for n in MORE_VELOCITIES:
            if n > m:
                out[log_velocities(g[0], g[-1], n)] = None
    return list(out) or [tuple(g)]


def _affects(q: Quantity, group: _Group) -> bool:
    return not q.vibration or q.vibration in group.levels


def _ratio(targets: Sequence[Target], fc: Forecast, group: _Group | None,
           min_fitted: float = 0.95) -> float:
    """The worst error / target over the targets' quantities (of ``group``'s levels):
    inf when one is not fitted in ``min_fitted`` of the draws."""
    worst = 0.0
    for t in targets:
        if not any(t.matches(q) for q in fc.quantities):
            return math.inf  # not fitted at all (pulls too short to be steady, say)
        for q in fc.quantities:
            if not t.matches(q) or (group is not None and not _affects(q, group)):
                continue
            e = t.error_of(q)
            if q.fitted < min_fitted * q.draws or not math.isfinite(e):
                return math.inf
            worst = max(worst, e / t.value)
    return worst


Choice = tuple[int | None, tuple[float, ...] | None, int | None]  # repeats, set, interior
#: (set, interior) -> (optimistic rig time, estimated rig time, estimated repeats)
Screened = dict[tuple[tuple[float, ...] | None, int | None], tuple[float, float, int | None]]


def _variant(choices: dict[tuple[str, ...], Choice], factor: float) -> Variant:
    per = tuple(LevelChoice(lv, r, vs, mid) for levels, (r, vs, mid) in choices.items()
                for lv in levels)
    return Variant(distance_factor=factor, per_level=per)


class _Forecaster:
    """What every stage of the search shares: the protocol, the model and the targets,
    each variant validated once, the forecasts counted, and the protocol's own forecast
    that "the same estimand" and the fits it keeps are judged against."""

    def __init__(self, plan: Plan, model: MeasurementModel, targets: Sequence[Target],
                 rig: RigConfig | None, *, draws: int, seed: int, keep_fits: bool) -> None:
        self.plan, self.model, self.targets, self.rig = plan, model, targets, rig
        self.draws, self.seed, self.keep_fits = draws, seed, keep_fits
        self.counts = {"full": 0, "screen": 0}
        self._loaded: dict[Variant, Plan | ProtocolError] = {}
        self.base = self.run(Variant(), draws)
        assert self.base.forecast is not None
        self.required = [q.key for q in self.base.forecast.quantities
                         if q.fitted >= 0.95 * q.draws]

    def load(self, v: Variant) -> Plan | ProtocolError:
        """The variant validated once (its rig time and its design both come from it)."""
        if v not in self._loaded:
            try:
                self._loaded[v] = load_variant(self.plan, v, self.rig)
            except ProtocolError as exc:
                self._loaded[v] = exc
        return self._loaded[v]

    def seconds(self, v: Variant) -> float:
        p = self.load(v)
        return math.inf if isinstance(p, ProtocolError) else p.estimated_s

    def run(self, v: Variant, n: int) -> Row:
        self.counts["full" if n >= self.draws else "screen"] += 1
        p = self.load(v)
        if isinstance(p, ProtocolError):
            return Row("target", v.describe(), v, math.nan, None,
                       p.problems[0] if p.problems else "invalid")
        return Row("target", v.describe(), v, p.estimated_s,
                   forecast(design(p), self.model, draws=n, seed=self.seed))

    def shifted(self, fc: Forecast, se: float = 0.0, group: _Group | None = None) -> bool:
        """Whether a targeted quantity's mean (of ``group``'s levels) moved from the
        protocol's by more than its target error: another estimand (a curved regime read
        as linear, say), not the same quantity with the same error. ``se``: standard
        errors of the mean allowed on top (a screen's few draws)."""
        base = self.base.forecast
        for t in self.targets:
            for q in fc.quantities:
                b = base.get(q.key) if base else None
                if not t.matches(q) or b is None or not math.isfinite(b.mean) or (
                        group is not None and not _affects(q, group)):
                    continue
                allowed_shift = t.value * abs(b.mean) if t.relative else t.value
                if se and q.fitted > 1 and math.isfinite(q.sd):
                    allowed_shift += se * q.sd / math.sqrt(q.fitted)
                if abs(q.mean - b.mean) > allowed_shift:
                    return True
        return False

    def meets(self, row: Row, group: _Group | None = None) -> bool:
        """Every target met (only those of ``group``'s levels, when given: the other
        groups' fits read none of its points)."""
        fc = row.forecast
        if fc is None or self.shifted(fc, group=group):
            return False
        if group is None and not all(c.met for c in check(self.targets, fc)):
            return False
        for t in self.targets if group is not None else ():
            qs = [q for q in fc.quantities if t.matches(q)]
            if not qs or not all(q.fitted >= 0.95 * q.draws and t.error_of(q) <= t.value
                                 for q in qs if group is None or _affects(q, group)):
                return False
        base = self.base.forecast
        mine = [k for k in self.required if group is None or (
            (b := base.get(k) if base else None) is not None and _affects(b, group))]
        return not self.keep_fits or all(
            (q := fc.get(k)) is not None and q.fitted >= 0.95 * q.draws for k in mine)


class _Met(NamedTuple):
    """A velocity set verified in full: the repeats it needs (None where repeats are not
    a knob: the set meets as it is)."""

    repeats: int | None


class _GroupSearch:
    """Step 3 of the module doc for one group of levels: screen every candidate, refine
    the promising, verify from the cheapest (branch and bound on verified rig times).

    ``choices``: every group's choice so far (the groups searched before this one at
    theirs, the others at their largest), which rig times are compared with;
    ``as_seen``: the same with the groups not searched yet as written, which the
    candidates are forecast with (their fits read none of this group's points, and a
    smaller campaign is a faster draw)."""

    def __init__(self, fc: _Forecaster, g: _Group, choices: dict[tuple[str, ...], Choice],
                 as_seen: dict[tuple[str, ...], Choice], factor: float,
                 reps: Sequence[int], max_repeats: int, screen: int) -> None:
        self.fc, self.g, self.choices, self.as_seen = fc, g, choices, as_seen
        self.factor, self.reps, self.max_repeats, self.screen = factor, reps, max_repeats, screen
        self.r_ref = max(g.repeats, 2) if reps else None
        self.refine = max(fc.draws // 4, screen)
        self.candidates = 0  # screened
        self.in_reach = 0  # screened and not dropped
        self.refined = 0

    def trial(self, r: int | None, vs: tuple[float, ...] | None, mid: int | None, *,
              seen: bool = False) -> Variant:
        """The whole protocol with this group at (r, vs, mid); the other groups as in
        ``as_seen`` (forecasts) or ``choices`` (rig times)."""
        others = self.as_seen if seen else self.choices
        return _variant({**others, self.g.levels: (r, vs, mid)}, self.factor)

    def need(self, ratio: float, mid: int | None) -> int | bool | None:
        """The repeats a screened ratio asks for (None: repeats not allowed), or False
        when out of reach (more than the most repeats, by the law's margin)."""
        if self.r_ref is None:
            return None if ratio <= 1.0 else False
        if self.r_ref * ratio**2 > self.max_repeats * 1.25:
            return False
        return min(max((mid or 0) + 1, math.ceil(self.r_ref * ratio**2)), self.max_repeats)

    def scored(self, vs: tuple[float, ...] | None, mid: int | None, n: int
               ) -> tuple[float, float, int | None] | None:
        """Screened with ``n`` draws: (rig time at the optimistic need, at the estimate;
        the estimate's repeats), None when the set fails (not fitted, another estimand,
        out of reach even optimistically)."""
        row = self.fc.run(self.trial(self.r_ref, vs, mid, seen=True), n)
        f = row.forecast
        ratio = _ratio(self.fc.targets, f, self.g) if f is not None else math.inf
        if f is None or not math.isfinite(ratio) or self.fc.shifted(f, se=3.0):
            return None
        noise = Z_SCREEN / math.sqrt(2 * (n - 1))
        lo, mid_r = self.need(ratio / (1 + noise), mid), self.need(ratio, mid)
        if lo is False:
            return None
        est = self.max_repeats if mid_r is False else mid_r
        return (self.fc.seconds(self.trial(lo, vs, mid)),
                self.fc.seconds(self.trial(est, vs, mid)), est)

    def screened(self, sets: Sequence[tuple[float, ...] | None], ends: bool) -> Screened:
        """The uniform sets first; the ends-weighted variants of those in reach only
        (weighting the ends does not make a curved regime linear)."""
        first: Screened = {(vs, None): sc for vs in sets
                           if (sc := self.scored(vs, None, self.screen)) is not None}
        self.candidates = len(sets)
        if ends and self.r_ref is not None:
            for vs, _ in list(first):
                if len(vs or self.g.grid) >= 3:
                    for m in MID_REPEATS:
                        if m < self.r_ref and (sc := self.scored(vs, m, self.screen)) is not None:
                            first[(vs, m)] = sc
                        self.candidates += 1
        self.in_reach = len(first)
        return first

    def cheapest(self, sets: Sequence[tuple[float, ...] | None], ends: bool) -> Choice | None:
        """Branch and bound on verified rig times only: in the order of the screen's
        optimistic rig time, refine (more draws), then verify in full while the refined
        optimistic rig time is below the best verified; stop at the first whose screened
        optimistic rig time is not."""
        best: tuple[float, int | None, tuple[float, ...] | None, int | None] | None = None
        first = self.screened(sets, ends)
        for (vs, mid), sc in sorted(first.items(), key=lambda kv: (kv[1][0], kv[1][1])):
            if best is not None and sc[0] >= best[0]:
                break  # no cheaper candidate is left, even by the screen's luck
            if self.refine > self.screen:
                self.refined += 1
                sc2 = self.scored(vs, mid, self.refine)
                if sc2 is None or (best is not None and sc2[0] >= best[0]):
                    continue
                sc = sc2
            met = self._verified(vs, mid, sc[2], best[0] if best is not None else math.inf)
            if met is not None:
                c = self.fc.seconds(self.trial(met.repeats, vs, mid))
                if best is None or c < best[0]:
                    best = (c, met.repeats, vs, mid)
        return None if best is None else (best[1], best[2], best[3])

    def _verified(self, vs: tuple[float, ...] | None, mid: int | None, need: int | None,
                  bound: float) -> _Met | None:
        """The repeats that meet in full (`_verify`), None when none affordable does."""
        g, fc = self.g, self.fc
        found = _verify(
            lambda r: fc.run(self.trial(r, vs, mid, seen=True), fc.draws),
            lambda row: fc.meets(row, g),
            lambda row: _ratio(fc.targets, row.forecast, g) if row.forecast is not None
            else math.inf, need, self.reps,
            lambda r: fc.seconds(self.trial(r, vs, mid)) < bound, lowest=(mid or 0) + 1)
        return None if found is None else _Met(found[0])


def search(plan: Plan, model: MeasurementModel, targets: Sequence[Target],
           rig: RigConfig | None, *, allowed: Sequence[str] = ALLOWED, draws: int = 200,
           seed: int = 0, max_repeats: int = 12, keep_fits: bool = False,
           progress: Callable[[str], None] | None = None) -> Search:
    """The cheapest allowed protocol meeting every target (see the module doc)."""
    say = progress or (lambda msg: None)
    specs = design(plan)
    groups = _groups(specs, "per-level" in allowed)
    screen = max(draws // 10, 12)
    fc = _Forecaster(plan, model, targets, rig, draws=draws, seed=seed, keep_fits=keep_fits)
    base = fc.base

    # 1. reachable: every allowed knob at its largest
    reps = list(range(1, max_repeats + 1)) if "repeats" in allowed else []
    sets = {g: velocity_sets(g.grid) if "velocities" in allowed else [None] for g in groups}
    top_r = max(reps) if reps else None
    largest_sets = {g: max(sets[g], key=lambda s: len(s) if s else 0) for g in groups}
    choices: dict[tuple[str, ...], Choice] = {g.levels: (top_r, largest_sets[g], None)
                                              for g in groups}
    ends = "ends" in allowed and "repeats" in allowed
    factors = [f for f in DISTANCES if "distance" in allowed or f == 1.0]
    largest = fc.run(_variant(choices, max(factors)), draws)
    if largest.forecast is None or not fc.meets(largest):
        checks = check(targets, largest.forecast) if largest.forecast else []
        return Search(None, checks, largest, fc.counts["full"], fc.counts["screen"])

    # 2. distance: the shortest that costs at most DISTANCE_SLACK on any targeted error
    factor = 1.0
    if len(factors) > 1:
        ref = fc.run(Variant(), screen)
        r0 = _ratio(targets, ref.forecast, None) if ref.forecast else math.inf
        for f in sorted(factors):
            if f >= 1.0:
                break
            row = fc.run(Variant(distance_factor=f), screen)
            if row.forecast is not None and \
                    _ratio(targets, row.forecast, None) <= DISTANCE_SLACK * r0:
                factor = f
                break
        say(f"distance x{factor:g}")

    # 3. per group: screen every candidate, refine the promising, verify from the cheapest
    searched: set[tuple[str, ...]] = set()
    for g in groups:
        as_seen = {**choices, **{h.levels: (None, None, None) for h in groups
                                 if h.levels not in searched}}
        gs = _GroupSearch(fc, g, choices, as_seen, factor, reps, max_repeats, screen)
        best = gs.cheapest(sets[g], ends)
        if best is not None:
            choices[g.levels] = best
        searched.add(g.levels)
        r, vs, mid = choices[g.levels]
        say(f"{'/'.join(g.levels)}: "
            + (f"ends x{r}, interior x{mid}" if mid is not None else f"{r} repeats")
            + f", {len(vs or g.grid)} velocities ({gs.in_reach} of {gs.candidates} "
            f"screened candidates in reach, {gs.refined} refined with {gs.refine} draws)")

    # 4. the combination, in full
    v = _variant(choices, factor)
    row = fc.run(v, draws)
    for _ in range(len(groups) * 3):
        if fc.meets(row):
            break
        assert row.forecast is not None
        g = max(groups, key=lambda g: _ratio(targets, row.forecast, g)
                if row.forecast else 0.0)
        r, vs, mid = choices[g.levels]
        if r is None or r >= max_repeats:
            break
        choices[g.levels] = (r + 1, vs, mid)
        v = _variant(choices, factor)
        row = fc.run(v, draws)
    if not fc.meets(row):  # the Monte Carlo's scatter: the cheapest that met in full
        row = base if fc.meets(base) and base.rig_time_s <= largest.rig_time_s else largest
    elif fc.meets(base) and base.rig_time_s < row.rig_time_s:
        row = base  # nothing found beats the protocol as written: propose it unchanged
    row = replace(row, setting=row.variant.describe())
    assert row.forecast is not None
    lost = tuple(k for k in fc.required if (q := row.forecast.get(k)) is None
                 or q.fitted < 0.95 * q.draws)
    say(f"{fc.counts['full']} forecasts in full, {fc.counts['screen']} screens")
    return Search(row, check(targets, row.forecast), largest, fc.counts["full"],
                  fc.counts["screen"], lost)


def _verify(forecast_at: Callable[[int | None], Row], meets: Callable[[Row], bool],
            ratio_of: Callable[[Row], float], need: int | None, reps: Sequence[int],
            affordable: Callable[[int], bool], lowest: int = 1
            ) -> tuple[int | None, Row] | None:
    """The fewest repeats near ``need`` whose full forecast meets the targets. The full
    forecast at ``need`` gives the worst error / target ratio r; by the 1/sqrt(repeats)
    law ``need r^2`` repeats just meet. When ``need`` meets, one fewer is forecast while
    the law leaves it within the Monte Carlo's own scatter of meeting (``LAW_SLACK``);
    when it misses, ``ceil(need r^2)`` and one more are, while ``affordable`` (cheaper
    than the best set so far)."""
    if need is None:
        row = forecast_at(None)
        return (None, row) if meets(row) else None
    lo, hi = max(min(reps), lowest), max(reps)
    row = forecast_at(need)
    ratio = ratio_of(row)
    if not math.isfinite(ratio):
        return None
    if meets(row):
        r, best = need, row
        while r - 1 >= lo and need * ratio**2 <= (r - 1) * LAW_SLACK**2:
            lower = forecast_at(r - 1)
            if not meets(lower):
                break
            r, best = r - 1, lower
        return r, best
    law = min(max(lo, math.ceil(need * ratio**2 - 1e-9)), hi)
    if law <= need:  # the error is met, something else is not (another estimand)
        return None
    for r in range(law, min(law + 1, hi) + 1):
        if not affordable(r):
            return None
        row = forecast_at(r)
        if meets(row):
            return r, row
        if ratio_of(row) <= 1.0:  # the error is met, something else is not
            return None
    return None
