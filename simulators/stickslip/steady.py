"""Steady state of the spring-block model from the kernel's Poincare records.

The kernel emits one record per stick onset and one per drive period spent slipping.
A periodic orbit shows as a record sequence that repeats with some period ``p`` (in
records); its mean force is the friction integral over ``p`` records divided by their
duration, exact to round-off once the orbit has locked. Orbits that converge slowly
are extrapolated from the geometric decay of successive cycle means and, when that
decay is too slow, found directly by secant shooting on the onset phase. Orbits that
never lock (quasi-periodic or chaotic) are averaged over time with a batch-means error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import kernel

_MAX_CYCLE = 64  # longest record cycle searched for
_LOCK_TOL = 1e-7  # record keys this close are taken as the same point of the section
_CHUNK0 = 96
_CHUNK_MAX = 16384
_WINDOW = 4 * _MAX_CYCLE + 8  # records kept for cycle detection
_ROUNDOFF = 1e-14
_QUIET_SLIDING = 2000.0  # drive periods of one-way slip without a transition = sliding


@dataclass
class Steady:
    """What the solver found; :mod:`.api` turns it into the public result."""

    value: float
    error: float
    status: str  # locked, converging, averaged, stuck, sliding, unbounded, zeno, budget
    cycle_periods: float = 0.0
    onsets: bool = False  # the steady motion contains sticks
    transitions: bool = False  # it contains any transition at all
    periods: float = 0.0  # drive periods integrated


class _Records:
    """A sliding window of records plus running totals for long averages."""

    def __init__(self) -> None:
        self.fields = [np.zeros(0, np.int8), np.zeros(0), np.zeros(0), np.zeros(0, np.int8),
                       np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64)]
        self.total = 0
        self.chunks: list[tuple[float, float, int, int]] = []  # (dt, dI, onsets, events)
        self.amplitudes: list[float] = []  # largest section amplitude in each chunk
        self.quiet_periods = 0.0  # drive periods of positive slip with no transition

    def add(self, bufs: tuple, n: int) -> None:
        for i in range(8):
            self.fields[i] = np.concatenate((self.fields[i], bufs[i][:n]))[-_WINDOW:]
        self.total += n
        dt = float(bufs[4][:n].sum())
        di = float(bufs[5][:n].sum())
        self.chunks.append((dt, di, int((bufs[0][:n] == kernel.REC_ONSET).sum()),
                            int(bufs[7][:n].sum())))
        strobe = bufs[0][:n] == kernel.REC_STROBE
        if n and strobe.all() and (bufs[3][:n] > 0).all() and not bufs[7][:n].any():
            self.quiet_periods += float(bufs[6][:n].sum())
        else:
            self.quiet_periods = 0.0
        amp = np.hypot(bufs[1][:n], np.where(strobe, bufs[2][:n], 0.0))
        amp[~strobe] = np.abs(bufs[2][:n][~strobe])  # onset records hold x in field b
        self.amplitudes.append(float(amp.max()) if n else 0.0)

    def growing(self, scale: float) -> bool:
        """The amplitude keeps growing over chunks of doubling length: a resonance with
        too little friction to bound it (a bounded motion saturates instead)."""
        a = self.amplitudes
        if len(a) < 5 or a[-1] < 50.0 * scale:
            return False
        return a[-1] > 1.5 * a[-2] > 2.25 * a[-3] > 0.0 and a[-3] > a[-4] > a[-5]

    def cycle(self, tol: float) -> Steady | None:
        """The shortest record cycle whose mean has converged within ``tol``."""
        typ, a, b, s, dt, di, dp, ev = self.fields
        n = len(typ)
        for p in range(1, _MAX_CYCLE + 1):
            if n < 3 * p + 1:
                break
            last = slice(n - p, n)
            prev = slice(n - 2 * p, n - p)
            if not (np.array_equal(typ[last], typ[prev]) and np.array_equal(s[last], s[prev])):
                continue
            da = np.abs(a[last] - a[prev])
            onset = typ[last] == kernel.REC_ONSET
            da[onset] = np.minimum(da[onset], 2 * math.pi - da[onset])  # phases are circular
            dist = float(np.max(da + np.abs(b[last] - b[prev]) / (1.0 + np.abs(b[last]))))
            if dist > _LOCK_TOL:
                continue
            m = [float(di[n - (j + 1) * p:n - j * p].sum() / dt[n - (j + 1) * p:n - j * p].sum())
                 for j in range(3)]
            d12 = abs(m[0] - m[1])
            d23 = abs(m[1] - m[2])
            floor = _ROUNDOFF * (1.0 + abs(m[0])) * math.sqrt(p)
            # Points of the section still `dist` apart bound what the mean can still move.
            floor += 10.0 * dist * (1.0 + abs(m[0]))
            value = m[0]
            if dist < 1e-11 and d12 <= floor:  # locked to round-off
                err = floor
            elif d23 > d12:
                # Geometric convergence of the cycle means: extrapolate (Aitken) and
                # claim the whole correction as the error, which over-covers it.
                r = (m[0] - m[1]) / (m[1] - m[2])
                if abs(r) > 0.9:
                    continue
                corr = (m[0] - m[1]) * r / (1.0 - r)
                value = m[0] + corr
                err = abs(corr) + floor
            else:
                continue
            if err <= tol(value):
                return Steady(
                    value=value, error=err, status="locked",
                    cycle_periods=float(dp[last].sum()),
                    onsets=bool(onset.any()), transitions=bool(ev[last].sum() > 0),
                )
        return None

    def averaged(self) -> Steady:
        """Time average over the second half of the run, error from batch means."""
        chunks = self.chunks[len(self.chunks) // 2:] or self.chunks
        dts = np.array([c[0] for c in chunks])
        dis = np.array([c[1] for c in chunks])
        value = float(dis.sum() / dts.sum())
        if len(chunks) >= 4:
            means = dis / dts
            w = dts / dts.sum()
            var = float(np.sum(w * w * (means - value) ** 2)) * len(chunks) / (len(chunks) - 1)
            err = math.sqrt(var)
        else:
            err = abs(value)  # too little to say anything better
        return Steady(
            value=value, error=err, status="averaged",
            onsets=any(c[2] for c in chunks), transitions=any(c[3] for c in chunks),
        )


def _start_state(typ: int, sign: int, z: np.ndarray, V: float, gamma: float) -> tuple:
    """Kernel state at a section point: an onset phase, or (x, x') at drive phase 0."""
    if typ == kernel.REC_ONSET:
        th = float(z[0]) % (2 * math.pi)
        return sign, sign - gamma * math.sin(th), V, th
    return sign, float(z[0]), float(z[1]), 0.0


def _shoot(V: float, gamma: float, w: float, recs: _Records, tol, amp_limit: float):
    """Find a slowly attracting periodic orbit directly: Newton on the section map.

    The section map takes a section point through ``q`` records (one cycle) back to
    the section; its fixed point is the orbit. The Jacobian comes from finite
    differences (the map is piecewise smooth); the result is then verified by
    integrating a few cycles from it, so an unstable or spurious root is discarded.
    """
    typ, a, b, s, *_ = recs.fields
    n = len(typ)
    q = 0
    for p in range(1, _MAX_CYCLE + 1):
        if n < 2 * p + 1:
            break
        last, prev = slice(n - p, n), slice(n - 2 * p, n - p)
        if np.array_equal(typ[last], typ[prev]) and np.array_equal(s[last], s[prev]):
            q = p
            break
    if q == 0:
        return None
    t0, s0 = int(typ[-1]), int(s[-1])
    dim = 1 if t0 == kernel.REC_ONSET else 2
    z = np.array([a[-1]] if dim == 1 else [a[-1], b[-1]])

    def section_map(zz: np.ndarray) -> np.ndarray | None:
        bufs = kernel.new_buffers(q)
        n_out, status, _ = kernel.simulate(
            V, gamma, w, *_start_state(t0, s0, zz, V, gamma), q, math.inf, 200 * q + 10_000,
            amp_limit, *bufs,
        )
        if status != kernel.ST_BUDGET or n_out < q or bufs[0][q - 1] != t0 or bufs[3][q - 1] != s0:
            return None
        out = np.array([bufs[1][q - 1]] if dim == 1 else [bufs[1][q - 1], bufs[2][q - 1]])
        r = out - zz
        if dim == 1:
            r[0] = (r[0] + math.pi) % (2 * math.pi) - math.pi  # circular phase difference
        return r

    for _ in range(16):
        r = section_map(z)
        if r is None:
            return None
        if float(np.max(np.abs(r))) < 1e-13 * (1.0 + float(np.max(np.abs(z)))):
            break
        jac = np.empty((dim, dim))
        for j in range(dim):
            h = 1e-7 * (1.0 + abs(z[j]))
            zh = z.copy()
            zh[j] += h
            rh = section_map(zh)
            if rh is None:
                return None
            jac[:, j] = (rh - r) / h
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(step)):
            return None
        z = z + step
    else:
        return None
    # Verify: from the fixed point the cycle must repeat and its mean converge.
    bufs = kernel.new_buffers(4 * q)
    n_out, status, _ = kernel.simulate(
        V, gamma, w, *_start_state(t0, s0, z, V, gamma), 4 * q, math.inf, 800 * q + 10_000,
        amp_limit, *bufs,
    )
    if status != kernel.ST_BUDGET or n_out < 4 * q:
        return None
    check = _Records()
    check.add(bufs, n_out)
    found = check.cycle(tol)
    if found is not None:
        found.status = "shooting"
    return found


def solve(
    V: float,
    gamma: float,
    w: float,
    *,
    rtol: float,
    atol: float,
    max_records: int,
    min_periods: float = 0.0,
    max_periods: float = math.inf,
) -> Steady:
    """Run from rest (stuck, relaxed spring, drive phase 0) to the steady state."""

    def tol(m: float) -> float:
        return max(rtol * abs(m), atol)

    amp_limit = 1e4 * (1.0 + gamma + V)
    state = np.array([kernel.MODE_STICK, 0.0, V, 0.0])
    recs = _Records()
    chunk = _CHUNK0
    periods = 0.0
    shots = 0
    while True:
        bufs = kernel.new_buffers(chunk)
        budget = max_periods - periods
        n, status, _ = kernel.simulate(
            V, gamma, w, int(state[0]), state[1], state[2], state[3],
            chunk, budget, 200 * chunk + 10_000, amp_limit, *bufs,
        )
        out = bufs[-1]
        periods += out[4]
        recs.add(bufs, n)
        state = out[:4].copy()
        if status == kernel.ST_STUCK:
            # Stuck forever: F = x + gamma sin(theta) averages to x.
            return Steady(value=float(out[1]), error=0.0, status="stuck", periods=periods)
        if status == kernel.ST_SLIDING or (recs.quiet_periods >= _QUIET_SLIDING
                                           and periods >= min_periods):
            # Proved (the crest of the spring velocity stays below V), or observed: a
            # positive slip whose velocity only grazes V. Each graze lowers the free
            # oscillation towards the crest bound, so no stick of non-zero length and
            # no reversal can follow: F = 1.
            return Steady(value=1.0, error=0.0, status="sliding", periods=periods)
        if status == kernel.ST_BUDGET and recs.growing(1.0 + gamma + V):
            status = kernel.ST_UNBOUNDED
        if status == kernel.ST_UNBOUNDED:
            return Steady(value=math.nan, error=math.inf, status="unbounded", periods=periods)
        if status == kernel.ST_ZENO:
            res = recs.averaged()
            res.status = "zeno"
            res.periods = periods
            return res
        if periods >= min_periods:
            found = recs.cycle(tol)
            if found is None and recs.total >= 4 * _CHUNK0 and shots < 3:
                shots += 1
                found = _shoot(V, gamma, w, recs, tol, amp_limit)
            if found is not None:
                found.periods = periods
                return found
        if (recs.total >= max_records and periods >= min_periods) or periods >= max_periods:
            res = recs.averaged()
            res.periods = periods
            if res.error > tol(res.value):
                res.status = "budget"
            return res
        left = max_records - recs.total if periods >= min_periods else _CHUNK_MAX
        chunk = min(2 * chunk, _CHUNK_MAX, max(left, _CHUNK0))
