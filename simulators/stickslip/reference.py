"""Independent reference integrator of the rescaled spring-block model.

Written from the model equations only (stick: x' = V, F = x + gamma sin(w t), |F| < 1;
slip: x'' = -x + s - gamma sin(w t), s = sgn(V - x')), as a cross-check of the fast
event-driven solver. Each smooth piece (one stick or one slip) is integrated by
``scipy.integrate.solve_ivp`` with terminal events; the mode switch is decided at the
event with the derivative tests of a Filippov system, and the integrator restarts.

Time is kept as (whole drive periods, phase time within the period) and every piece is
integrated in its own local time, so a run of millions of periods keeps its precision.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy.integrate import solve_ivp

__all__ = ["BudgetExceeded", "ReferenceInfo", "reference_mean_force"]

#: Relative width of the |F| = 1 boundary band inside which the derivative test decides.
_BOUNDARY_TOL = 1e-10
#: A piece shorter than this fraction of a drive period counts as zero-length.
_ZERO_PIECE = 1e-13
#: Consecutive zero-length pieces tolerated before the run is declared pinned.
_MAX_ZERO_PIECES = 16
#: Default step cap in a slip, per drive or natural period (whichever is shorter).
_STEPS_PER_PERIOD = 40
#: Longest piece, in drive periods: bounds the local time so the phase stays exact.
_CHUNK_PERIODS = 64
#: Periods per settling block and default averaging window: a multiple of 1..6 so a
#: locked orbit of up to six drive periods averages exactly.
_BLOCK = 60
#: Longest block the free-oscillation rule below may ask for.
_MAX_BLOCK = 6000


class BudgetExceeded(RuntimeError):
    """The run hit its limit on RHS evaluations or wall time before finishing."""


@dataclass
class ReferenceInfo:
    """What a reference run did: event counts, cost and the extent of the motion."""

    method: str
    rtol: float
    atol: float
    transient_periods: int
    average_periods: int
    stick_to_slip: int = 0
    slip_to_stick: int = 0
    reversals: int = 0  # slip straight into the opposite slip
    grazings: int = 0  # V - x' touched zero but the slip went on
    pieces: int = 0
    zero_pieces: int = 0  # pieces shorter than 1e-13 periods (switch cascades)
    nfev: int = 0
    wall_time: float = 0.0
    stick_fraction: float = 0.0  # of the averaging window
    max_abs_x: float = 0.0
    max_abs_v: float = 0.0
    final_mode: str = ""
    settled: bool = True  # successive block means agreed to settle_rtol
    settle_change: float = 0.0  # their last relative change
    settle_error: float = 0.0  # geometric estimate of the change still to come

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


class _Budget:
    """Counts RHS calls and raises once a limit is passed (so nothing can hang)."""

    def __init__(self, max_rhs_evals: int | None, wall_time_limit: float | None) -> None:
        self.max_rhs_evals = max_rhs_evals
        self.deadline = None if wall_time_limit is None else time.perf_counter() + wall_time_limit
        self.calls = 0

    def tick(self) -> None:
        self.calls += 1
        if self.max_rhs_evals is not None and self.calls > self.max_rhs_evals:
            raise BudgetExceeded(f"more than {self.max_rhs_evals} RHS evaluations")
        # The clock is read rarely: it costs as much as the RHS itself.
        if self.deadline is not None and self.calls % 512 == 0:
            if time.perf_counter() > self.deadline:
                raise BudgetExceeded("wall-time limit reached")


@dataclass
class _Piece:
    """The end of one smooth piece: its length, final state, event and cost."""

    length: float
    y_end: np.ndarray
    event: int | None
    nfev: int
    max_abs_x: float
    max_abs_v: float


def _piece_of(sol, nfev: int) -> _Piece:
    max_v = float(np.max(np.abs(sol.y[1]))) if sol.y.shape[0] == 3 else 0.0
    return _Piece(float(sol.t[-1]), sol.y[:, -1], _fired(sol), nfev,
                  float(np.max(np.abs(sol.y[0]))), max_v)


def _stick_piece(x0, phase0, velocity, gamma, omega, t_len, opts, budget) -> _Piece:
    """Integrate one stick piece; y = (x, integral of F)."""

    def rhs(t, y):
        budget.tick()
        return np.array([velocity, y[0] + gamma * math.sin(phase0 + omega * t)])

    # F - 1 crossing upward, F + 1 crossing downward: only outward crossings end a stick.
    # At t = 0 the functions report "inside": the mode was chosen for that instant, and
    # a value of exactly zero there would let the root finder return t = 0 whenever one
    # long first step brackets the true crossing.
    def upper(t, y):
        if t == 0.0:
            return -1.0
        return y[0] + gamma * math.sin(phase0 + omega * t) - 1.0

    def lower(t, y):
        if t == 0.0:
            return 1.0
        return y[0] + gamma * math.sin(phase0 + omega * t) + 1.0

    upper.terminal, upper.direction = True, 1.0
    lower.terminal, lower.direction = True, -1.0
    # No step cap needed: x is linear in t, so the events are exact on any interpolant.
    sol = solve_ivp(rhs, (0.0, t_len), [x0, 0.0], events=(upper, lower), **opts["stick"])
    return _piece_of(sol, sol.nfev)


def _slip_piece(x0, v0, sign, phase0, velocity, gamma, omega, t_len, opts, budget) -> _Piece:
    """Integrate one slip piece; y = (x, v, integral of F)."""

    def rhs(t, y):
        budget.tick()
        return np.array([y[1], -y[0] + sign - gamma * math.sin(phase0 + omega * t), sign])

    # sign * (V - v) is positive during the slip; its downward zero ends it. It starts at
    # zero, so t = 0 reports "inside" for the reason given in _stick_piece.
    def relative(t, y):
        if t == 0.0:
            return 1.0
        return sign * (velocity - y[1])

    relative.terminal, relative.direction = True, -1.0
    sol = solve_ivp(rhs, (0.0, t_len), [x0, v0, 0.0], events=(relative,), **opts["slip"])
    return _piece_of(sol, sol.nfev)


def _fired(sol) -> int | None:
    if sol.status == 1:
        for i, te in enumerate(sol.t_events):
            if len(te):
                return i
    if sol.status < 0:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    return None


def _stick_or_slip(force: float, dforce: float, d2force: float) -> int:
    """Mode after the relative velocity vanishes: 0 for stick, else the slip sign.

    ``dforce`` and ``d2force`` are the time derivatives the stick force would have
    (V + gamma w cos, -gamma w^2 sin). Inside the |F| = 1 band the stick is kept only
    if it would move the force inward (Filippov: the sliding vector field points in).
    """
    if abs(force) < 1.0 - _BOUNDARY_TOL:
        return 0
    side = 1 if force > 0 else -1
    if abs(force) > 1.0 + _BOUNDARY_TOL:
        return side
    outward = side * dforce
    if outward == 0.0:
        outward = side * d2force
    return side if outward > 0.0 else 0


class _Runner:
    """The model's state on the wrapped clock, advanced piece by piece."""

    def __init__(self, velocity, gamma, omega, x0, opts, budget, info):
        self.velocity, self.gamma, self.omega = velocity, gamma, omega
        self.period = 2.0 * math.pi / omega
        self.opts, self.budget, self.info = opts, budget, info
        self.n_done, self.tau = 0, 0.0  # whole periods elapsed, time into the current one
        self.x, self.v = x0, velocity
        self.mode = 0  # 0: stick, +1/-1: slip with F = mode
        if abs(x0) >= 1.0:  # the spring cannot be held: it starts slipping
            self.mode = 1 if x0 > 0 else -1
        self.stick_time = 0.0
        self._zero_run = 0

    def advance(self, periods: int) -> float:
        """Integrate ``periods`` whole drive periods; return the integral of F over them."""
        stop = self.n_done + periods
        parts: list[float] = []
        while self.n_done < stop:
            parts.append(self._piece(stop))
        return math.fsum(parts)

    def _piece(self, stop: int) -> float:
        velocity, gamma, omega, period = self.velocity, self.gamma, self.omega, self.period
        info, mode = self.info, self.mode
        to_stop = (stop - self.n_done) * period - self.tau
        t_len = min(to_stop, _CHUNK_PERIODS * period)
        phase0 = omega * self.tau
        if mode == 0:
            piece = _stick_piece(self.x, phase0, velocity, gamma, omega, t_len,
                                 self.opts, self.budget)
        else:
            piece = _slip_piece(self.x, self.v, mode, phase0, velocity, gamma, omega,
                                t_len, self.opts, self.budget)
        info.pieces += 1
        info.nfev += piece.nfev
        h, y_end, event = piece.length, piece.y_end, piece.event
        info.max_abs_x = max(info.max_abs_x, piece.max_abs_x)
        info.max_abs_v = max(info.max_abs_v, piece.max_abs_v)
        if mode == 0:
            self.stick_time += h
        # Advance the wrapped clock; land exactly on the stop when the piece reached it.
        if event is None and t_len == to_stop:
            self.n_done, self.tau = stop, 0.0
        else:
            tau = self.tau + h
            wraps = int(tau // period)
            self.n_done, self.tau = self.n_done + wraps, tau - wraps * period
        self.x = float(y_end[0])
        if event is None:
            if mode != 0:
                self.v = float(y_end[1])
            return float(y_end[-1])
        self._switch(event, h)
        return float(y_end[-1])

    def _switch(self, event: int, h: float) -> None:
        """Decide the next mode from the state at the switching instant."""
        info, mode = self.info, self.mode
        zero = h < _ZERO_PIECE * self.period
        info.zero_pieces += zero
        self._zero_run = self._zero_run + 1 if zero else 0
        phase = self.omega * self.tau
        force = self.x + self.gamma * math.sin(phase)
        dforce = self.velocity + self.gamma * self.omega * math.cos(phase)
        d2force = -self.gamma * self.omega**2 * math.sin(phase)
        if mode == 0:
            info.stick_to_slip += 1
            new_mode = 1 if event == 0 else -1
        else:
            new_mode = _stick_or_slip(force, dforce, d2force)
            if new_mode == 0:
                info.slip_to_stick += 1
            elif new_mode == mode:
                info.grazings += 1
            else:
                info.reversals += 1
        self.v = self.velocity  # every switch happens at zero relative velocity
        if self._zero_run > _MAX_ZERO_PIECES:
            # The derivative tests and the integrator disagree at a degenerate tangency:
            # fail loudly rather than spin on one instant.
            raise RuntimeError(
                f"pinned at a switching instant: mode {mode} -> {new_mode}, x={self.x!r}, "
                f"phase={phase!r}, F={force!r}, dF/dt={dforce!r}")
        self.mode = new_mode


def _default_block(omega: float) -> int:
    """Block length in drive periods; also whole free periods when w is a whole number.

    The undamped free oscillation lasts w drive periods. A block that does not hold a
    whole number of them leaves its decaying remnant in the block means (measured at
    w = 100: 1.5e-9 relative after 3000 periods with 60-period blocks, 3e-12 with 100).
    """
    whole = round(omega)
    if omega > 1.0 and abs(omega - whole) < 1e-9:
        block = math.lcm(_BLOCK, whole)
        if block <= _MAX_BLOCK:
            return block
    return _BLOCK


def _settle(runner: _Runner, block: int, tol: float, max_periods: int) -> tuple[int, list[float]]:
    """Run blocks until two successive block means agree to ``tol`` (relative).

    Returns the periods run and the relative changes between successive block means.
    """
    scale = block * runner.period
    previous = runner.advance(block) / scale
    done = block
    changes: list[float] = []
    while done < max_periods:
        current = runner.advance(block) / scale
        done += block
        changes.append(abs(current - previous) / max(abs(current), 1e-300))
        if changes[-1] <= tol:
            break
        previous = current
    return done, changes


def _tail_estimate(changes: list[float]) -> float:
    """Distance still to go if the block means converge geometrically (relative)."""
    if not changes:
        return math.inf
    if len(changes) < 2 or changes[-1] == 0.0:
        return changes[-1]
    ratio = changes[-1] / changes[-2] if changes[-2] > 0 else 1.0
    return changes[-1] * ratio / (1.0 - ratio) if ratio < 1.0 else math.inf


def reference_mean_force(
    velocity: float,
    gamma: float,
    omega: float,
    *,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol: float = 1e-12,
    transient_periods: int | None = None,
    average_periods: int | None = None,
    max_step: float | None = None,
    x0: float = 0.0,
    settle_rtol: float = 1e-11,
    max_transient_periods: int = 20_000,
    max_rhs_evals: int | None = None,
    wall_time_limit: float | None = None,
) -> tuple[float, ReferenceInfo]:
    """Steady-state time average of the friction force, by event-located solve_ivp.

    The run starts stuck, phase 0, with the spring at ``x0``. It discards
    ``transient_periods`` whole drive periods or, when that is None, blocks of
    ``average_periods`` periods (default: 60, or its least common multiple with w when w
    is a whole number above 1) until two successive block means agree to
    ``settle_rtol`` (at most ``max_transient_periods``; ``info.settled`` tells), then
    averages F over ``average_periods`` whole periods. ``max_step`` defaults to none in
    a stick and, in a slip, 1/40 of the shorter of the drive and the natural period.
    Raises :class:`BudgetExceeded`
    past ``max_rhs_evals`` RHS calls or ``wall_time_limit`` seconds.
    """
    if velocity < 0 or gamma < 0 or omega <= 0:
        raise ValueError("need velocity >= 0, gamma >= 0, omega > 0")
    if average_periods is None:
        average_periods = _default_block(omega)
    if average_periods < 1:
        raise ValueError("average_periods must be >= 1")
    start_wall = time.perf_counter()
    base = {"method": method, "rtol": rtol, "atol": atol}
    if max_step is None:
        # Long slip steps cost accuracy at rtol 1e-10 (measured: <F> off by ~1e-10
        # relative uncapped or capped at P/8, ~1e-13 at P/40-P/50), in the steps and in
        # events found on their interpolant. A stick needs no cap: x is linear in t, so
        # any interpolant places its events exactly.
        slip_cap = min(2.0 * math.pi / omega, 2.0 * math.pi) / _STEPS_PER_PERIOD
        opts = {"stick": {**base, "max_step": math.inf}, "slip": {**base, "max_step": slip_cap}}
    else:
        opts = {"stick": {**base, "max_step": max_step}, "slip": {**base, "max_step": max_step}}
    info = ReferenceInfo(method, rtol, atol, 0, average_periods)
    runner = _Runner(velocity, gamma, omega, x0, opts, _Budget(max_rhs_evals, wall_time_limit),
                     info)
    if transient_periods is None:
        info.transient_periods, changes = _settle(
            runner, average_periods, settle_rtol, max_transient_periods)
        info.settle_change = changes[-1] if changes else math.inf
        info.settled = info.settle_change <= settle_rtol
        info.settle_error = _tail_estimate(changes)
    else:
        info.transient_periods = transient_periods
        runner.advance(transient_periods)
    runner.stick_time = 0.0
    integral = runner.advance(average_periods)
    total = average_periods * runner.period
    info.final_mode = {0: "stick", 1: "slip+", -1: "slip-"}[runner.mode]
    info.stick_fraction = runner.stick_time / total
    info.wall_time = time.perf_counter() - start_wall
    return integral / total, info
