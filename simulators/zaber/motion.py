"""Closed-form trapezoidal motion of one axis, in microsteps and seconds.

A trajectory is a list of constant-acceleration segments
``(t_start, x_start, v_start, accel, t_end)``; the last one of a plan is at rest with
``t_end = inf``. Nothing integrates numerically, so hours of virtual time cost nothing.
"""

from __future__ import annotations

import math
from bisect import bisect_right

Segment = tuple[float, float, float, float, float]
INF = math.inf


def state_in(seg: Segment, t: float) -> tuple[float, float]:
    """Position and velocity inside ``seg`` at time ``t`` (clamped to its end)."""
    t0, x0, v0, a, t1 = seg
    tau = max(0.0, min(t, t1) - t0)
    return x0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau


def state_at(segments: list[Segment], t: float) -> tuple[float, float]:
    """Position and velocity of a trajectory at ``t`` (before it: its first state)."""
    if not segments:
        return 0.0, 0.0
    i = bisect_right([s[0] for s in segments], t) - 1
    return state_in(segments[max(i, 0)], t)


def _sign(x: float) -> float:
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0


def _seg(t: float, x: float, v: float, a: float, dur: float) -> tuple[Segment, float, float, float]:
    seg = (t, x, v, a, t + dur)
    x1, v1 = state_in(seg, t + dur)
    return seg, t + dur, x1, v1


def plan_to(
    t: float, x: float, v: float, target: float, vmax: float, accel: float
) -> list[Segment]:
    """Segments from state (x, v) at t to rest at ``target``, cruising at most ``vmax``."""
    out: list[Segment] = []
    eps = 1e-9
    while True:
        d = target - x
        stop_dist = v * abs(v) / (2 * accel)
        wrong_way = v != 0 and (_sign(v) != _sign(d) or abs(stop_dist) > abs(d) + eps)
        if wrong_way or abs(v) > vmax + eps:
            # brake first (to rest, or down to vmax), then plan again from there
            v_goal = 0.0 if wrong_way else _sign(v) * vmax
            seg, t, x, v = _seg(t, x, v, -_sign(v) * accel, abs(v - v_goal) / accel)
            v = v_goal
            out.append(seg)
            continue
        break
    d = target - x
    if abs(d) <= eps and abs(v) <= eps:
        out.append((t, target, 0.0, 0.0, INF))
        return out
    s = _sign(d) if d != 0 else _sign(v)
    dist, u0 = abs(d), abs(v)
    peak = max(math.sqrt(accel * dist + 0.5 * u0 * u0), u0)
    if peak <= vmax:
        up, cruise, top = (peak - u0) / accel, 0.0, peak
    else:
        top = vmax
        up = (vmax - u0) / accel
        cruise = (dist - (vmax**2 - u0**2) / (2 * accel) - vmax**2 / (2 * accel)) / vmax
    for a, dur in ((s * accel, up), (0.0, max(cruise, 0.0)), (-s * accel, top / accel)):
        if dur > 0:
            seg, t, x, v = _seg(t, x, v, a, dur)
            out.append(seg)
    out.append((t, target, 0.0, 0.0, INF))
    return out


def stop_plan(t: float, x: float, v: float, accel: float) -> list[Segment]:
    """Decelerate at ``accel`` to rest."""
    if v == 0:
        return [(t, x, 0.0, 0.0, INF)]
    seg, t1, x1, _ = _seg(t, x, v, -_sign(v) * accel, abs(v) / accel)
    return [seg, (t1, x1, 0.0, 0.0, INF)]


def first_crossing(seg: Segment, p: float, side: float) -> float | None:
    """Earliest time in ``seg`` at which the axis passes ``p`` going towards ``side``."""
    t0, x0, v0, a, t1 = seg
    dur = t1 - t0
    f0 = side * (x0 - p)
    fv, fa = side * v0, side * a
    if f0 >= 0 and (fv > 0 or (fv == 0 and fa > 0)):
        return t0
    roots: list[float] = []
    if fa == 0:
        if fv != 0:
            roots.append(-f0 / fv)
    else:
        disc = fv * fv - 2 * fa * f0
        if disc >= 0:
            r = math.sqrt(disc)
            roots += [(-fv - r) / fa, (-fv + r) / fa]
    good = [tau for tau in roots if 0 < tau <= dur and fv + fa * tau > 0]
    return t0 + min(good) if good else None
