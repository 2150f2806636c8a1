"""Event-driven, piecewise-analytic integrator of the rescaled spring-block model.

Model (paper, section 4), rescaled: block at constant velocity ``V``, spring coordinate
``x`` with restoring force ``-x``, drive ``gamma sin(theta)``, ``theta = w t``.

* stick: ``x' = V``, friction ``F = x + gamma sin(theta)`` while ``|F| < 1``;
* slip:  ``x'' = -x + s - gamma sin(theta)`` with ``s = F = sgn(V - x')``.

Both phases have closed forms. Only the transition instants need root finding, and
every root is *bracketed with a proof*: a stick force is a line plus a sinusoid, whose
monotone pieces are known exactly; a slip relative velocity is excluded from zero over a
step by a Taylor bound with a rigorous bound on its third derivative. A missed root would
be a wrong answer, so no root is searched for by sampling.

The kernel writes *records* (Poincare-section crossings) into preallocated arrays:

* type ``REC_ONSET``: a stick -> slip onset, key ``(theta, x)``; one number (theta) fixes
  the state since ``x = s - gamma sin(theta)`` and ``x' = V`` there;
* type ``REC_STROBE``: the drive phase crossing 0 during a slip, key ``(x, x')``.

Each record also holds the time, the friction integral and the drive periods elapsed
since the previous record, as increments (never cumulative: a sum over 1e9 time units
would cost the precision of a short cycle). Long sticks skip whole drive periods in
closed form, and the drive phase is carried wrapped in [0, 2 pi) with whole periods
removed exactly, so 1e7 periods keep the phase to round-off.

Compiled with numba when available; the same code runs as plain Python otherwise
(``SONORIG_NO_JIT=1``), which is how the tests reach every branch.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # numba is a declared dependency; plain Python keeps the code debuggable
    if os.environ.get("SONORIG_NO_JIT"):
        raise ImportError
    from numba import njit
except ImportError:  # pragma: no cover - exercised only without numba

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f


TWO_PI = 2.0 * math.pi

# Record types.
REC_ONSET = 0
REC_STROBE = 1

# Kernel exit status.
ST_BUDGET = 0  # stopped on the record / period / step budget: the normal exit
ST_STUCK = 1  # stuck forever (V = 0 and |x| + gamma < 1)
ST_SLIDING = 2  # positive slip forever: F = +1 from here on
ST_UNBOUNDED = 3  # spring amplitude beyond the bound: undamped resonance
ST_ZENO = 4  # more transitions in one drive period than the budget allows

# Pieces for trajectories.
MODE_STICK = 0

_TOUCH_TOL = 1e-12  # |F| this close to 1 at a slip end is a grazing contact
_ZENO_EVENTS = 100_000  # transitions within one drive period that mean an accumulation
_ROOT_ITERS = 200


@njit(cache=True)
def _wrap(theta: float) -> float:
    """Phase in [0, 2 pi)."""
    # Arguments stay within a few periods (whole periods are removed upstream), so the
    # subtraction below is exact to round-off.
    theta = theta - TWO_PI * math.floor(theta / TWO_PI)
    if theta >= TWO_PI:
        theta -= TWO_PI
    return theta


@njit(cache=True)
def _sinc(y: float) -> float:
    """sin(y) / y, exact at and near 0."""
    if abs(y) < 1e-4:
        y2 = y * y
        return 1.0 - y2 / 6.0 + y2 * y2 / 120.0
    return math.sin(y) / y


@njit(cache=True)
def slip_state(s, x0, v0, th0, gamma, w, tau):
    """Position and velocity after a slip of duration ``tau`` from ``(x0, v0, th0)``.

    The forced part with zero initial conditions is written with a sinc so the same
    expression holds at, near and away from the resonance w = 1 with no cancellation.
    """
    c = math.cos(tau)
    sn = math.sin(tau)
    psi = th0 + 0.5 * (w + 1.0) * tau
    sc = _sinc(0.5 * (w - 1.0) * tau)
    k = -gamma / (1.0 + w)
    u = k * (-tau * math.cos(psi) * sc + math.cos(th0) * sn)
    du = k * (w * tau * math.sin(psi) * sc + math.sin(th0) * sn)
    y0 = x0 - s
    x = s + y0 * c + v0 * sn + u
    v = -y0 * sn + v0 * c + du
    return x, v


@njit(cache=True)
def _stick_force(xb, V, gamma, w, thb, sigma):
    return xb + V * sigma + gamma * math.sin(thb + w * sigma)


@njit(cache=True)
def _stick_root(xb, V, gamma, w, thb, target, a, b):
    """Root of F(sigma) = target on [a, b] where F is monotone and brackets target."""
    fa = _stick_force(xb, V, gamma, w, thb, a) - target
    fb = _stick_force(xb, V, gamma, w, thb, b) - target
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    x = 0.5 * (a + b)
    scale = 2e-16 * (abs(xb) + abs(V * b) + gamma + 1.0)
    for _ in range(_ROOT_ITERS):
        fx = _stick_force(xb, V, gamma, w, thb, x) - target
        if abs(fx) <= scale:
            return x
        if (fx < 0.0) == (fa < 0.0):
            a, fa = x, fx
        else:
            b, fb = x, fx
        d = V + gamma * w * math.cos(thb + w * x)
        xn = x - fx / d if d != 0.0 else 0.5 * (a + b)
        if not (a < xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 4e-16 * max(1.0, abs(x)) or b - a <= 4e-16 * max(1.0, abs(b)):
            return xn
        x = xn
    return x


@njit(cache=True)
def stick_end(xb, thb, V, gamma, w):
    """End of a stick that starts at ``(xb, thb)``: first outward crossing of |F| = 1.

    Returns ``(k, sigma, sign)``: the stick lasts ``k`` whole drive periods plus
    ``sigma``; ``sign`` is the sign of F at the end (the slip direction), 0 if the stick
    never ends (V = 0 and the force never reaches 1).
    """
    T = TWO_PI / w
    if V <= 0.0:
        # Without block motion the force is periodic: it ends within a period or never.
        if abs(xb) + gamma < 1.0 or gamma == 0.0:
            return 0, 0.0, 0
    if gamma * w <= V:
        # F is non-decreasing: only +1 can be reached. Skip the periods where even the
        # top of the oscillation stays below 1.
        kf = (1.0 - gamma - xb) / (V * T)
        k = math.floor(kf) if kf > 1.0 else 0
        xk = xb + V * k * T
        hi = (1.0 + gamma - xk) / V
        if hi < 0.0:
            hi = 0.0
        return k, _stick_root(xk, V, gamma, w, thb, 1.0, 0.0, hi), 1
    c = V / (gamma * w)
    ph_max = math.acos(-c)  # local maximum of F: F' = 0 and F'' < 0
    ph_min = TWO_PI - ph_max
    # Walk monotone pieces for a little over one drive period.
    sigma = 0.0
    th = thb
    for _ in range(6):
        # Direction from the phase, not from F' (which is 0 at the piece ends).
        increasing = th < ph_max or th >= ph_min
        if increasing:
            nxt = ph_max - th
        else:
            nxt = ph_min - th
        if nxt <= 0.0:
            nxt += TWO_PI
        if nxt > TWO_PI:
            nxt -= TWO_PI
        end = sigma + nxt / w
        f_end = _stick_force(xb, V, gamma, w, thb, end)
        if increasing and f_end >= 1.0:
            return 0, _stick_root(xb, V, gamma, w, thb, 1.0, sigma, end), 1
        if (not increasing) and f_end <= -1.0:
            return 0, _stick_root(xb, V, gamma, w, thb, -1.0, sigma, end), -1
        sigma = end
        th = ph_max if increasing else ph_min  # exact, where the piece ends
        if sigma > T:
            break
    if V <= 0.0:
        return 0, 0.0, 0  # one full period without reaching +-1: stuck forever
    # Now at a piece boundary after more than one period; maxima grow by V T per period
    # and minima too, so -1 is out of reach. Find the next maximum and skip to the first
    # one that reaches 1.
    nxt = ph_max - th
    if nxt <= 0.0:
        nxt += TWO_PI
    sm = sigma + nxt / w
    fm = _stick_force(xb, V, gamma, w, thb, sm)
    k = 0
    if fm < 1.0:
        k = math.ceil((1.0 - fm) / (V * T))
    xk = xb + V * k * T
    # Guard against round-off in the ceil: the k-th maximum must reach 1.
    while _stick_force(xk, V, gamma, w, thb, sm) < 1.0:
        k += 1
        xk = xb + V * k * T
    rise = (ph_max - ph_min) % TWO_PI / w  # duration of an increasing piece
    lo = sm - rise
    if k == 0 and lo < sigma:
        lo = sigma
    return k, _stick_root(xk, V, gamma, w, thb, 1.0, lo, sm), 1


@njit(cache=True)
def _slip_gap(s, x, v, th, V, gamma, w):
    """Gap g = -s (x' - V) >= 0 during a slip, and its first two derivatives."""
    g0 = -s * (v - V)
    g1 = s * (x + gamma * math.sin(th)) - 1.0
    g2 = s * (v + gamma * w * math.cos(th))
    return g0, g1, g2


@njit(cache=True)
def _excluded(g0, g1, g2, m3, d):
    """True if g0 + g1 t + g2 t^2/2 - m3 t^3/6 > 0 on (0, d]: then the gap has no zero."""
    q = g0 + d * (g1 + d * (0.5 * g2 - d * m3 / 6.0))
    if not q > 0.0:
        return False
    if g0 == 0.0 and g1 < 0.0:
        return False
    disc = g2 * g2 + 2.0 * m3 * g1
    if disc >= 0.0:
        tc = (g2 - math.sqrt(disc)) / m3  # the local minimum of the cubic
        if 0.0 < tc < d:
            qc = g0 + tc * (g1 + tc * (0.5 * g2 - tc * m3 / 6.0))
            if not qc > 0.0:
                return False
    return True


@njit(cache=True)
def _monotone_down(g1, g2, m3, d):
    """True if the gap's derivative stays negative on [0, d] (a unique zero there)."""
    return g1 < 0.0 and g1 + d * (g2 + 0.5 * m3 * d) < 0.0


@njit(cache=True)
def _slip_root(s, x0, v0, th0, V, gamma, w, d):
    """Zero of the gap on (0, d], where the gap is decreasing and changes sign."""
    a = 0.0
    b = d
    t = 0.5 * d
    scale = 2e-16 * (abs(v0) + abs(V) + abs(x0) + gamma + 1.0)
    for _ in range(_ROOT_ITERS):
        x, v = slip_state(s, x0, v0, th0, gamma, w, t)
        g = -s * (v - V)
        if abs(g) <= scale:
            return t
        if g > 0.0:
            a = t
        else:
            b = t
        dg = s * (x + gamma * math.sin(th0 + w * t)) - 1.0
        tn = t - g / dg if dg < 0.0 else 0.5 * (a + b)
        if not (a < tn < b):
            tn = 0.5 * (a + b)
        if abs(tn - t) <= 4e-16 * max(1.0, t) or b - a <= 4e-16 * max(1.0, b):
            return tn
        t = tn
    return t


@njit(cache=True)
def _put_record(recs, n, typ, a, b, sign, dt, di, dp, ev):
    """Write record ``n``; ``recs`` is the tuple of record arrays."""
    recs[0][n] = typ
    recs[1][n] = a
    recs[2][n] = b
    recs[3][n] = sign
    recs[4][n] = dt
    recs[5][n] = di
    recs[6][n] = dp
    recs[7][n] = ev


@njit(cache=True)
def _put_piece(pieces, i, mode, x, v, th, tau, k):
    pieces[i, 0] = mode
    pieces[i, 1] = x
    pieces[i, 2] = v
    pieces[i, 3] = th
    pieces[i, 4] = tau
    pieces[i, 5] = k


@njit(cache=True)
def simulate(
    V,
    gamma,
    w,
    mode,
    x,
    v,
    th,
    max_records,
    max_periods,
    max_steps,
    amp_limit,
    rec_type,
    rec_a,
    rec_b,
    rec_s,
    rec_dt,
    rec_di,
    rec_dp,
    rec_ev,
    pieces,
    state_out,
):
    """Integrate from ``(mode, x, v, th)`` and fill the record arrays.

    ``mode`` is 0 for stick, +1 / -1 for slip with friction +1 / -1. ``pieces`` is a
    (n, 7) array that receives (mode, x, v, theta, duration, k_periods, 0) of every
    piece when its length is > 0 (for trajectories), else it is ignored.
    Returns ``(n_records, status, n_pieces)``; ``state_out`` receives the final
    ``(mode, x, v, th, periods)``. ``rec_ev`` counts the transitions (stick onsets,
    slip ends) since the previous record.
    """
    T = TWO_PI / w
    recs = (rec_type, rec_a, rec_b, rec_s, rec_dt, rec_di, rec_dp, rec_ev)
    n = 0
    npieces = 0
    maxp = pieces.shape[0]
    acc_dt = 0.0
    acc_di = 0.0
    acc_dp = 0.0
    acc_ev = 0
    periods = 0.0
    steps = 0
    status = ST_BUDGET
    events_this_period = 0
    last_period_mark = 0.0
    step = 0.1 / max(1.0, w)
    force_graze = False
    while n < max_records and periods < max_periods and steps < max_steps:
        if maxp > 0 and npieces >= maxp:
            break  # the caller wants every piece: stop where the buffer ends
        steps += 1
        if math.floor(periods) > last_period_mark:
            last_period_mark = math.floor(periods)
            events_this_period = 0
        if mode == MODE_STICK:
            k, sigma, sign = stick_end(x, th, V, gamma, w)
            if sign == 0:
                status = ST_STUCK
                break
            tau = k * T + sigma
            th1 = _wrap(th + w * sigma)
            acc_dt += tau
            acc_di += tau * (x + 0.5 * V * tau) + gamma / w * (math.cos(th) - math.cos(th1))
            acc_dp += k + w * sigma / TWO_PI
            periods += k + w * sigma / TWO_PI
            if npieces < maxp:
                _put_piece(pieces, npieces, 0.0, x, V, th, tau, k)
                npieces += 1
            x = x + V * tau
            th = th1
            v = V
            mode = sign
            _put_record(recs, n, REC_ONSET, th, x, sign, acc_dt, acc_di, acc_dp, acc_ev + 1)
            n += 1
            acc_dt = 0.0
            acc_di = 0.0
            acc_dp = 0.0
            acc_ev = 0
            events_this_period += 1
            if events_this_period > _ZENO_EVENTS:
                status = ST_ZENO
                break
            continue
        # Slip with friction s = mode: advance to the first zero of the gap or the
        # drive-phase section, whichever comes first.
        s = float(mode)
        y0 = x - s
        r0 = math.sqrt(y0 * y0 + v * v)
        if r0 > amp_limit:
            status = ST_UNBOUNDED
            break
        if s > 0.0 and abs(w - 1.0) > 1e-6:
            # Amplitude of the free oscillation about the forced response: if even its
            # crest stays below V the slip never ends.
            G = gamma / (1.0 - w * w)
            yh = y0 + G * math.sin(th)
            vh = v + G * w * math.cos(th)
            if math.sqrt(yh * yh + vh * vh) + abs(G) * w < V * (1.0 - 1e-12) - 1e-300:
                status = ST_SLIDING
                break
        to_section = (TWO_PI - th) / w
        g0, g1, g2 = _slip_gap(s, x, v, th, V, gamma, w)
        if force_graze or (g0 <= 0.0 and g1 >= -1e-14 and g2 > 0.0):
            # Leaving a tangency (or the onset of the slip): the gap is ~0 and ~flat
            # but curving up; the exact tangency values make the bound valid.
            g0 = 0.0
            g1 = 0.0 if g1 < 0.0 else g1
        force_graze = False
        d = min(step, to_section)
        event = 0  # 0 none, 1 gap zero at tau_ev, 2 section
        tau_ev = 0.0
        while True:
            if to_section * w < 1e-13:
                event = 2  # the phase is at the section to round-off
                tau_ev = to_section
                break
            m3 = r0 + gamma * d + gamma * (1.0 + w * w)
            if _excluded(g0, g1, g2, m3, d):
                if d >= to_section:
                    event = 2
                    tau_ev = to_section
                else:
                    tau_ev = d
                break
            _xd, vd = slip_state(s, x, v, th, gamma, w, d)
            gd = -s * (vd - V)
            if gd <= 0.0 and _monotone_down(g1, g2, m3, d) and g0 > 0.0:
                tau_ev = _slip_root(s, x, v, th, V, gamma, w, d)
                event = 1
                break
            if d < 1e-15 * max(1.0, 1.0 / w):
                # A tangency at the anchor: the gap is 0 to round-off with no slope.
                tau_ev = 0.0
                event = 1
                break
            d *= 0.5
        steps += 1
        if event == 0:
            step = min(2.0 * d, 4.0, 2.0 * T)
        else:
            step = max(d, 1e-6 / max(1.0, w))
        x1, v1 = slip_state(s, x, v, th, gamma, w, tau_ev)
        th1 = _wrap(th + w * tau_ev)
        if event == 2:
            th1 = 0.0
        if npieces < maxp and tau_ev > 0.0:
            _put_piece(pieces, npieces, s, x, v, th, tau_ev, 0.0)
            npieces += 1
        acc_dt += tau_ev
        acc_di += s * tau_ev
        dp = w * tau_ev / TWO_PI
        if event == 2:
            dp = (TWO_PI - th) / TWO_PI
        acc_dp += dp
        periods += dp
        x, v, th = x1, v1, th1
        if event == 2:
            _put_record(recs, n, REC_STROBE, x, v, mode, acc_dt, acc_di, acc_dp, acc_ev)
            n += 1
            acc_dt = 0.0
            acc_di = 0.0
            acc_dp = 0.0
            acc_ev = 0
        elif event == 1:
            events_this_period += 1
            if events_this_period > _ZENO_EVENTS:
                status = ST_ZENO
                break
            f = x + gamma * math.sin(th)
            if s * f < -1.0:
                mode = -mode  # the spring cannot be held: the slip reverses
                v = V
                acc_ev += 1
            elif s * f > 1.0 - _TOUCH_TOL and s * (V + gamma * w * math.cos(th)) >= 0.0:
                # Grazing: the stick force would leave the cone at once; keep slipping.
                v = V
                force_graze = True
            else:
                mode = MODE_STICK
                v = V
                acc_ev += 1
    state_out[0] = mode
    state_out[1] = x
    state_out[2] = v
    state_out[3] = th
    state_out[4] = periods
    # What accumulated after the last record is dropped: means are taken over whole
    # records only.
    return n, status, npieces


def new_buffers(max_records: int, max_pieces: int = 0):
    """Preallocated arrays for :func:`simulate`."""
    return (
        np.zeros(max_records, np.int8),
        np.zeros(max_records),
        np.zeros(max_records),
        np.zeros(max_records, np.int8),
        np.zeros(max_records),
        np.zeros(max_records),
        np.zeros(max_records),
        np.zeros(max_records, np.int64),
        np.zeros((max_pieces, 7)),
        np.zeros(5),
    )


@njit(cache=True)
def sample_pieces(pieces, t, V, gamma, w, final):
    """Evaluate the closed forms of recorded pieces at sorted sample times ``t``.

    Samples past the last piece continue from the final state ``final`` (as written by
    :func:`simulate` into ``state_out``) in its mode, which is exact when the run ended
    stuck or sliding forever.
    """
    n = t.size
    xs = np.empty(n)
    vs = np.empty(n)
    fs = np.empty(n)
    ms = np.empty(n, np.int8)
    j = 0
    start = 0.0
    npieces = pieces.shape[0]
    for i in range(n):
        while j < npieces and t[i] > start + pieces[j, 4]:
            start += pieces[j, 4]
            j += 1
        if j < npieces:
            m = pieces[j, 0]
            x0 = pieces[j, 1]
            v0 = pieces[j, 2]
            th0 = pieces[j, 3]
        else:
            m = final[0]
            x0 = final[1]
            v0 = final[2]
            th0 = final[3]
        tau = t[i] - start
        if tau < 0.0:
            tau = 0.0
        if m == 0.0:
            x = x0 + V * tau
            xs[i] = x
            vs[i] = V
            fs[i] = x + gamma * math.sin(th0 + w * tau)
        else:
            x, v = slip_state(m, x0, v0, th0, gamma, w, tau)
            xs[i] = x
            vs[i] = v
            fs[i] = m
        ms[i] = int(m)
    return xs, vs, fs, ms
