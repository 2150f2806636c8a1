"""The cheapest allowed protocol that meets every ``--target``: a search per knob and per
vibration level instead of over the whole product of the knobs.

The knobs (``--allow``): ``repeats`` (1 .. max), ``velocities`` (which velocities each
sweep pulls at: log-even subsets of the protocol's own, or more log-spaced over its
range), ``per-level`` (repeats and velocities chosen for each vibration level apart, the
sweep then split per level: `rig.plan.levels`), ``distance`` (a factor on every pull).
Never changed: the preparation, the tare, the levels themselves, the sweep's order
keyword and seed, the fault policies, the interlocks, and what the model does not know.

1. Reachable? Every allowed knob at its largest; when that misses a target, nothing
   smaller is tried (exit 1 with the best reachable error).
2. Distance, on the protocol as written: the shortest pull (never longer than written)
   whose screened forecast errors stay within 5 % of those at the protocol's own
   distance (common random numbers make the comparison exact up to the design): the
   distance only moves the within-pull noise and the overshoot's leftover, which the run
   scatter dwarfs.
3. Per group of levels (each level when ``per-level`` is allowed, else all together):
   every candidate velocity set is screened once, with a tenth of the draws at a
   reference number of repeats; its worst error / target ratio r over the targets this
   group's fits carry gives the repeats it needs, ``ceil(R_ref r^2)`` (the errors fall
   as 1/sqrt(repeats) when the run scatter sets them); the sets are ranked by the rig
   time of that need and verified in full draws from the cheapest, the repeats moved by
   one until the forecast just meets. The other groups stay at their largest meanwhile:
   the fits of one level (V* at the top level, beta and mu_eff(V0) at each) read only
   that level's points, so the groups are searched one after the other, not together.
4. The combination is forecast in full; should a target miss by the Monte Carlo's
   scatter, the repeats of its group go up by one until it meets.

A candidate meets the targets when each targeted quantity is fitted in 95 % of the draws
with an error at or below its target, and its mean lies within the target error of the
protocol's own mean (a set that reads the curved regime as linear buys a small error on
another quantity: that is not the same V*).

The number of forecasts grows with the number of candidate sets per group plus a few
verifications: for paper-wire (2 levels, 8 velocities, 92 sets each) about 190 screens
and 10-20 full forecasts, where the product of the per-level knobs would be millions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from rig.config import RigConfig
from rig.plan.design import PullSpec, Variant, design, load_variant, log_velocities
from rig.plan.forecast import Forecast, Quantity
from rig.plan.levels import LevelChoice
from rig.plan.model import MeasurementModel
from rig.plan.target import Check, Target, check
from rig.plan.variations import Row, evaluate
from rig.protocol.errors import ProtocolError
from rig.vocabulary.plan import Plan

ALLOWED = ("repeats", "distance", "velocities", "per-level")
DISTANCES = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
MORE_VELOCITIES = (10, 12, 16)  # log-spaced over the range, beyond the protocol's own
DISTANCE_SLACK = 1.05  # a shorter pull may cost at most this factor on an error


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


def _variant(choices: dict[tuple[str, ...], tuple[int | None, tuple[float, ...] | None]],
             factor: float) -> Variant:
    per = tuple(LevelChoice(lv, r, vs) for levels, (r, vs) in choices.items()
                for lv in levels)
    return Variant(distance_factor=factor, per_level=per)


def search(plan: Plan, model: MeasurementModel, targets: Sequence[Target],
           rig: RigConfig | None, *, allowed: Sequence[str] = ALLOWED, draws: int = 200,
           seed: int = 0, max_repeats: int = 12, keep_fits: bool = False,
           progress: Callable[[str], None] | None = None) -> Search:
    """The cheapest allowed protocol meeting every target (see the module doc)."""
    say = progress or (lambda msg: None)
    specs = design(plan)
    groups = _groups(specs, "per-level" in allowed)
    screen = max(draws // 10, 12)
    counts = {"full": 0, "screen": 0}
    cost_cache: dict[Variant, float] = {}

    def seconds(v: Variant) -> float:
        if v not in cost_cache:
            try:
                cost_cache[v] = load_variant(plan, v, rig).estimated_s
            except ProtocolError:
                cost_cache[v] = math.inf
        return cost_cache[v]

    def run(v: Variant, n: int) -> Row:
        counts["full" if n >= draws else "screen"] += 1
        return evaluate(plan, v, model, rig, draws=n, seed=seed, family="target",
                        setting=v.describe())

    base = run(Variant(), draws)
    assert base.forecast is not None
    required = [q.key for q in base.forecast.quantities if q.fitted >= 0.95 * q.draws]

    def shifted(fc: Forecast) -> bool:
        """Whether a targeted quantity's mean moved from the protocol's by more than its
        target error: another estimand (a curved regime read as linear, say), not the
        same quantity with the same error."""
        for t in targets:
            for q in fc.quantities:
                b = base.forecast.get(q.key) if base.forecast else None
                if not t.matches(q) or b is None or not math.isfinite(b.mean):
                    continue
                allowed_shift = t.value * abs(b.mean) if t.relative else t.value
                if abs(q.mean - b.mean) > allowed_shift:
                    return True
        return False

    def meets(row: Row) -> bool:
        fc = row.forecast
        if fc is None or not all(c.met for c in check(targets, fc)) or shifted(fc):
            return False
        return not keep_fits or all(
            (q := fc.get(k)) is not None and q.fitted >= 0.95 * q.draws for k in required)

    reps = list(range(1, max_repeats + 1)) if "repeats" in allowed else []
    sets = {g: velocity_sets(g.grid) if "velocities" in allowed else [None] for g in groups}
    top_r = max(reps) if reps else None
    largest_sets = {g: max(sets[g], key=lambda s: len(s) if s else 0) for g in groups}
    choices = {g.levels: (top_r, largest_sets[g]) for g in groups}
    factors = [f for f in DISTANCES if "distance" in allowed or f == 1.0]
    largest_v = _variant(choices, max(factors))
    largest = run(largest_v, draws)
    if largest.forecast is None or not meets(largest):
        checks = check(targets, largest.forecast) if largest.forecast else []
        return Search(None, checks, largest, counts["full"], counts["screen"])

    # 2. distance: the shortest that costs at most DISTANCE_SLACK on any targeted error
    factor = 1.0
    if len(factors) > 1:
        ref = run(Variant(), screen)
        r0 = _ratio(targets, ref.forecast, None) if ref.forecast else math.inf
        for f in sorted(factors):
            if f >= 1.0:
                break
            row = run(Variant(distance_factor=f), screen)
            if row.forecast is not None and \
                    _ratio(targets, row.forecast, None) <= DISTANCE_SLACK * r0:
                factor = f
                break
        say(f"distance x{factor:g}")

    # 3. per group: screen every set, rank by the rig time of the repeats it needs
    for g in groups:
        r_ref = max(g.repeats, 2) if reps else None
        ranked = []
        for vs in sets[g]:
            trial = {**choices, g.levels: (r_ref, vs)}
            row = run(_variant(trial, factor), screen)
            ratio = _ratio(targets, row.forecast, g) if row.forecast else math.inf
            if not math.isfinite(ratio):
                continue
            if r_ref is None:
                if ratio > 1.25:
                    continue
                need = None
            else:
                need = min(max(1, math.ceil(r_ref * ratio**2)), max_repeats)
                if r_ref * ratio**2 > max_repeats * 1.25:
                    continue
            cost = seconds(_variant({**choices, g.levels: (need, vs)}, factor))
            if math.isfinite(cost):
                ranked.append((cost, need, vs))
        ranked.sort(key=lambda c: c[0])
        best: tuple[float, int | None, tuple[float, ...] | None] | None = None
        for cost, need, vs in ranked[:8]:
            if best is not None and cost >= best[0]:
                break
            bound = best[0] if best is not None else math.inf
            found = _verify(lambda r, vs=vs, key=g.levels: run(
                _variant({**choices, key: (r, vs)}, factor), draws), meets, need, reps,
                lambda r, vs=vs, key=g.levels, bound=bound: seconds(
                    _variant({**choices, key: (r, vs)}, factor)) < bound)
            if found is not None:
                r, _row = found
                c = seconds(_variant({**choices, g.levels: (r, vs)}, factor))
                if best is None or c < best[0]:
                    best = (c, r, vs)
        if best is not None:
            choices[g.levels] = (best[1], best[2])
        say(f"{'/'.join(g.levels)}: {choices[g.levels][0]} repeats, "
            f"{len(choices[g.levels][1] or g.grid)} velocities")

    # 4. the combination, in full
    v = _variant(choices, factor)
    row = run(v, draws)
    for _ in range(len(groups) * 3):
        if meets(row):
            break
        assert row.forecast is not None
        g = max(groups, key=lambda g: _ratio(targets, row.forecast, g)
                if row.forecast else 0.0)
        r, vs = choices[g.levels]
        if r is None or r >= max_repeats:
            break
        choices[g.levels] = (r + 1, vs)
        v = _variant(choices, factor)
        row = run(v, draws)
    if not meets(row):  # the Monte Carlo's scatter: the cheapest that met in full
        row = base if meets(base) and base.rig_time_s <= largest.rig_time_s else largest
    row = replace(row, setting=row.variant.describe())
    assert row.forecast is not None
    lost = tuple(k for k in required if (q := row.forecast.get(k)) is None
                 or q.fitted < 0.95 * q.draws)
    say(f"{counts['full']} forecasts in full, {counts['screen']} screens")
    return Search(row, check(targets, row.forecast), largest, counts["full"],
                  counts["screen"], lost)


def _verify(forecast_at: Callable[[int | None], Row], meets: Callable[[Row], bool],
            need: int | None, reps: Sequence[int], affordable: Callable[[int], bool]
            ) -> tuple[int | None, Row] | None:
    """The fewest repeats near ``need`` whose full forecast meets the targets: down from
    ``need`` while it meets, else up at most 2 (the 1/sqrt(repeats) law is not off by
    more) while ``affordable`` (cheaper than the best set so far)."""
    if need is None:
        row = forecast_at(None)
        return (None, row) if meets(row) else None
    row = forecast_at(need)
    if meets(row):
        r = need
        while r - 1 >= min(reps):
            lower = forecast_at(r - 1)
            if not meets(lower):
                break
            r, row = r - 1, lower
        return r, row
    for r in range(need + 1, min(need + 2, max(reps)) + 1):
        if not affordable(r):
            return None
        row = forecast_at(r)
        if meets(row):
            return r, row
    return None
