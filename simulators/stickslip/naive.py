"""Naive fixed-step integrator of the spring-block model: the baseline to beat.

Semi-implicit Euler with a step-wise stick test, as one would first write it: a stuck
spring moves with the block until |x + gamma sin(w t)| reaches 1; a slipping spring is
stepped with F = s until the relative velocity V - v changes sign, then it sticks if
|F| <= 1 or reverses. First order in dt; switching instants are only known to one step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["naive_mean_force", "naive_mean_force_grid"]


@njit(cache=False)
def _mean_force(velocity, gamma, sin_table, dt, periods, discard):
    steps = sin_table.size
    first_kept = int(periods * discard) * steps
    total = periods * steps
    x, v = 0.0, velocity
    stuck, sign = True, 1.0
    acc = 0.0
    for k in range(total):
        drive = gamma * sin_table[k % steps]  # exact phase: steps per period is whole
        if stuck:
            force = x + drive
            if abs(force) < 1.0:
                x += velocity * dt
                if k >= first_kept:
                    acc += force
                continue
            stuck = False
            sign = 1.0 if force > 0 else -1.0
        v += (-x + sign - drive) * dt
        x += v * dt
        if k >= first_kept:
            acc += sign
        if sign * (velocity - v) <= 0.0:
            force = x + gamma * sin_table[(k + 1) % steps]
            if abs(force) <= 1.0:
                stuck = True
                v = velocity
            else:
                sign = 1.0 if force > 0 else -1.0
    return acc / (total - first_kept)


def _table(omega: float, dt: float) -> tuple[np.ndarray, float]:
    """Sine of the drive phase over one period, with dt shrunk to fit it whole."""
    period = 2.0 * math.pi / omega
    steps = max(1, math.ceil(period / dt))
    return np.sin(2.0 * math.pi * np.arange(steps) / steps), period / steps


def naive_mean_force(
    velocity: float, gamma: float, omega: float, *, dt: float, periods: int,
    discard: float = 0.5,
) -> float:
    """<F> from ``periods`` drive periods at step ~``dt``, dropping the first ``discard``.

    ``dt`` is rounded down so that a drive period is a whole number of steps.
    """
    if dt <= 0 or periods < 2 or not 0.0 <= discard < 1.0:
        raise ValueError("need dt > 0, periods >= 2 and 0 <= discard < 1")
    table, step = _table(omega, dt)
    return float(_mean_force(float(velocity), float(gamma), table, step, int(periods), discard))


def naive_mean_force_grid(
    velocities: np.ndarray, gammas: np.ndarray, omega: float, *, dt: float, periods: int,
    discard: float = 0.5,
) -> np.ndarray:
    """:func:`naive_mean_force` over broadcast arrays of velocities and gammas."""
    v_arr, g_arr = np.broadcast_arrays(np.asarray(velocities, float), np.asarray(gammas, float))
    table, step = _table(omega, dt)
    out = np.empty(v_arr.shape)
    for idx in np.ndindex(v_arr.shape):
        out[idx] = _mean_force(v_arr[idx], g_arr[idx], table, step, int(periods), discard)
    return out
