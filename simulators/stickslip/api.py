"""Public API of the spring-block solver: mean force, threshold, grids, trajectories.

All quantities are in the model's rescaled units (forces in units of mu N, time in
1 / omega0): ``velocity`` is V~, ``gamma`` the drive amplitude, ``omega`` the drive
frequency over the spring's natural frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from . import kernel, steady

DEFAULT_MAX_RECORDS = 200_000


class ModelInputError(ValueError):
    """A model parameter is outside the range where the model is defined."""


class Regime(StrEnum):
    """What the steady motion looks like."""

    STUCK = "stuck"  # no slip ever (only at V = 0)
    STICK_SLIP = "stick-slip"  # sticks alternate with slips
    SLIDING = "sliding"  # one-way slip forever: <F> = 1
    SLIPPING = "slipping"  # always slipping, the slip direction reverses: no stick
    UNBOUNDED = "unbounded"  # undamped resonance: the amplitude grows without bound

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class MeanForce:
    """Steady-state mean friction force and how it was obtained.

    ``value`` is NaN only when ``regime`` is UNBOUNDED (there is no steady state).
    ``error`` is an estimated absolute error. ``method`` says how the steady state was
    reached: ``locked`` (the orbit repeats; the mean over one cycle is exact),
    ``shooting`` (a slowly attracting orbit found by Newton on the section map),
    ``averaged`` (no periodic orbit: time average, batch-means error), ``stuck``,
    ``sliding`` (proved: the slip can never end), ``unbounded``, ``budget`` (the record
    budget ran out before the requested tolerance) or ``zeno`` (transitions
    accumulated). ``cycle_periods`` is the length of the locked orbit in drive periods.
    """

    value: float
    error: float
    regime: Regime
    method: str
    cycle_periods: float
    periods: float

    @property
    def converged(self) -> bool:
        return self.method not in ("budget", "zeno")


def _check(name: str, value: float, *, low: float | None = None, positive: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ModelInputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ModelInputError(f"{name} must be finite, got {value!r}")
    if positive and value <= 0.0:
        raise ModelInputError(f"{name} must be > 0, got {value!r}")
    if low is not None and value < low:
        raise ModelInputError(f"{name} must be >= {low}, got {value!r}")
    return value


def mean_force(
    velocity: float,
    gamma: float,
    omega: float,
    *,
    rtol: float = 1e-6,
    atol: float = 1e-13,
    min_periods: float = 0.0,
    max_records: int = DEFAULT_MAX_RECORDS,
) -> MeanForce:
    """Steady-state mean friction force <F~> of the spring-block model.

    The run starts from rest (stuck, relaxed spring, drive phase 0). ``min_periods``
    forces at least that many drive periods of integration before a steady state is
    accepted (to stress long runs); ``max_records`` bounds the work.
    """
    velocity = _check("velocity", velocity)
    gamma = _check("gamma", gamma, low=0.0)
    omega = _check("omega", omega, positive=True)
    rtol = _check("rtol", rtol, positive=True)
    if rtol < 1e-13 or rtol > 0.1:
        raise ModelInputError(f"rtol must be within [1e-13, 0.1], got {rtol!r}")
    if velocity < 0.0:
        # Mirror symmetry x -> -x, drive phase -> phase + pi: <F>(-V) = -<F>(V).
        r = mean_force(-velocity, gamma, omega, rtol=rtol, atol=atol,
                       min_periods=min_periods, max_records=max_records)
        return MeanForce(-r.value, r.error, r.regime, r.method, r.cycle_periods, r.periods)
    res = steady.solve(velocity, gamma, omega, rtol=rtol, atol=float(atol),
                       max_records=int(max_records), min_periods=float(min_periods))
    if res.transitions and abs(res.value - 1.0) <= max(res.error, 1e-13):
        # The slip velocity only touches V (grazing, sticks of zero length): this is
        # sliding, and its mean is 1 exactly.
        res.value, res.error, res.transitions = 1.0, 0.0, False
    return MeanForce(
        value=res.value,
        error=res.error,
        regime=_regime(res),
        method=res.status,
        cycle_periods=res.cycle_periods,
        periods=res.periods,
    )


def _regime(res: steady.Steady) -> Regime:
    if res.status == "stuck":
        return Regime.STUCK
    if res.status == "unbounded":
        return Regime.UNBOUNDED
    if res.status == "sliding" or not res.transitions:
        return Regime.SLIDING
    return Regime.STICK_SLIP if res.onsets else Regime.SLIPPING


@dataclass(frozen=True)
class Threshold:
    """The V -> 0 limit of <F~>, extrapolated from a geometric sequence of velocities."""

    value: float
    error: float
    exponent: float  # the fitted approach <F>(V) - F_th ~ V^exponent
    velocities: tuple[float, ...]
    forces: tuple[float, ...]


THRESHOLD_VELOCITIES = (1e-6, 1e-8, 1e-10)


def threshold_estimate(gamma: float, omega: float) -> Threshold:
    """Low-velocity threshold with its error.

    <F~>(V) approaches its limit as a power of V (V^(1/2) for gamma < 1: each drive
    period the stick ends a little past the crest of the drive). Three velocities a
    factor 100 apart give the exponent and a Richardson extrapolation; the error is the
    change of the extrapolation when the largest velocity is dropped.
    """
    gamma = _check("gamma", gamma, low=0.0)
    omega = _check("omega", omega, positive=True)
    rs = [mean_force(v, gamma, omega, rtol=1e-10) for v in THRESHOLD_VELOCITIES]
    if any(r.regime is Regime.UNBOUNDED for r in rs):
        return Threshold(math.nan, math.inf, math.nan, THRESHOLD_VELOCITIES,
                         tuple(r.value for r in rs))
    f1, f2, f3 = (r.value for r in rs)
    ratio = THRESHOLD_VELOCITIES[0] / THRESHOLD_VELOCITIES[1]
    d12, d23 = f1 - f2, f2 - f3
    num_err = max(r.error for r in rs)
    if abs(d23) <= 10 * num_err or abs(d12) <= 10 * num_err or d12 * d23 <= 0.0:
        # Already flat at these velocities: the smallest one is the limit.
        return Threshold(f3, abs(d23) + num_err, math.nan, THRESHOLD_VELOCITIES, (f1, f2, f3))
    q = d12 / d23  # = ratio ** exponent for a power-law approach
    exponent = math.log(q) / math.log(ratio) if q > 1.0 else math.nan
    if not q > 1.0:
        return Threshold(f3, abs(d23) + num_err, math.nan, THRESHOLD_VELOCITIES, (f1, f2, f3))
    limit = f3 - d23 / (q - 1.0)
    limit_two = f3 - d23 / (ratio**0.5 - 1.0)  # the same with the gamma < 1 exponent 1/2
    err = min(abs(limit - limit_two), abs(d23)) + num_err
    return Threshold(limit, err, exponent, THRESHOLD_VELOCITIES, (f1, f2, f3))


def threshold(gamma: float, omega: float) -> float:
    """The V -> 0 limit of the mean friction force <F~> (see :func:`threshold_estimate`)."""
    return threshold_estimate(gamma, omega).value


@dataclass(frozen=True)
class Grid:
    """Mean force on a (gamma, velocity) grid: arrays of shape (n_gamma, n_velocity)."""

    velocities: np.ndarray
    gammas: np.ndarray
    omega: float
    values: np.ndarray
    errors: np.ndarray
    regimes: np.ndarray  # of Regime values as strings


def mean_force_grid(
    velocities: np.ndarray | list[float],
    gammas: np.ndarray | list[float],
    omega: float,
    *,
    rtol: float = 1e-6,
) -> Grid:
    """:func:`mean_force` over every (gamma, velocity) pair."""
    vs = np.atleast_1d(np.asarray(velocities, dtype=float))
    gs = np.atleast_1d(np.asarray(gammas, dtype=float))
    values = np.empty((gs.size, vs.size))
    errors = np.empty_like(values)
    regimes = np.empty(values.shape, dtype=object)
    for i, g in enumerate(gs):
        for j, v in enumerate(vs):
            r = mean_force(v, g, omega, rtol=rtol)
            values[i, j], errors[i, j], regimes[i, j] = r.value, r.error, r.regime.value
    return Grid(vs, gs, float(omega), values, errors, regimes)


@dataclass(frozen=True)
class Trajectory:
    """Sampled motion: time, spring coordinate, its velocity, friction force, mode."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    force: np.ndarray
    mode: np.ndarray  # 0 stick, +1 / -1 slip with friction +1 / -1


def trajectory(
    velocity: float,
    gamma: float,
    omega: float,
    *,
    duration: float,
    samples: int = 2000,
    skip: float = 0.0,
) -> Trajectory:
    """The motion from rest over ``[skip, skip + duration]`` (rescaled time), sampled
    uniformly, for plots. ``skip`` drops a transient first (it is integrated, not drawn).
    """
    velocity = _check("velocity", velocity, low=0.0)
    gamma = _check("gamma", gamma, low=0.0)
    omega = _check("omega", omega, positive=True)
    duration = _check("duration", duration, positive=True)
    skip = _check("skip", skip, low=0.0)
    if samples < 2:
        raise ModelInputError(f"samples must be >= 2, got {samples!r}")
    t_end = skip + duration
    periods = t_end * omega / (2 * math.pi) + 1.0
    size = 1024
    while True:
        bufs = kernel.new_buffers(size, size)
        _, status, npieces = kernel.simulate(
            velocity, gamma, omega, kernel.MODE_STICK, 0.0, velocity, 0.0,
            size, periods, 10**8, 1e4 * (1.0 + gamma + velocity), *bufs,
        )
        pieces = bufs[-2][:npieces]
        covered = float(pieces[:, 4].sum()) if npieces else 0.0
        if covered >= t_end or status != kernel.ST_BUDGET or bufs[-1][4] >= periods:
            break
        size *= 4
    t = np.linspace(skip, t_end, samples)
    x, v, f, mode = kernel.sample_pieces(pieces, t, velocity, gamma, omega, bufs[-1])
    return Trajectory(t, x, v, f, mode)
