"""The independent reference integrator, the event-driven solver and the naive baseline.

The reference is checked against what the model gives in closed form; then the fast
solver is checked against the reference (they share no code) and the naive integrator
must approach the reference as its step shrinks.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
import sys

import numpy as np
import pytest

from simulators.stickslip.constants import (
    FIGURE4A_GAMMAS,
    FIGURE4A_OMEGA,
    FIGURE4A_VELOCITIES,
)
from simulators.stickslip.naive import naive_mean_force, naive_mean_force_grid
from simulators.stickslip.reference import BudgetExceeded, reference_mean_force

W = FIGURE4A_OMEGA


def _arcsin_limit(velocity: float, gamma: float, omega: float) -> float:
    amplitude = omega * gamma / abs(omega**2 - 1.0)
    return 2.0 / math.pi * math.asin(velocity / amplitude)


@pytest.mark.parametrize(("velocity", "gamma"), [(10.0, 1.4), (3.1622776601683795, 0.28),
                                                 (2.0, 7.0)])
def test_pure_sliding_gives_exactly_one(velocity: float, gamma: float) -> None:
    # V above every spring velocity: F = +1 at all times once the transient is gone.
    mean, info = reference_mean_force(velocity, gamma, W)
    assert mean == pytest.approx(1.0, abs=1e-14)
    assert info.stick_fraction == 0.0 and info.final_mode == "slip+"


def test_grazing_slip_without_drive_never_sticks() -> None:
    # gamma = 0: after loading, x = 1 + V sin t and V - x' = V (1 - cos t) only touches
    # zero with F = 1 moving outward, so the Filippov test must keep it slipping.
    mean, info = reference_mean_force(0.1, 0.0, W)
    assert mean == pytest.approx(1.0, abs=1e-14)
    assert info.slip_to_stick == 0


def test_block_at_rest_stays_stuck_with_zero_mean() -> None:
    mean, info = reference_mean_force(0.0, 0.5, W, x0=0.2)
    assert mean == pytest.approx(0.2, abs=1e-12)  # the drive averages out over whole periods
    assert info.stick_to_slip == 0 and info.stick_fraction == pytest.approx(1.0)


# Measured with the reference (V << A, settle 1e-10): (<F> / arcsin - 1) * gamma^2 is
# 1.278 at gamma 7, 1.235 at 20, 1.230 at 50. The arcsin law ignores the spring's reply
# to the friction square wave; its velocity triangle (peak ~pi/(2w)) shifts the switching
# phase by delta = pi (w^2 - 1) / (2 w^2 gamma), raising <F> by ~delta^2 / 2
# (= 1.209 / gamma^2 at w = 10). So the formula holds to 2.6 % at gamma 7 and 0.31 % at 20.
@pytest.mark.parametrize(("gamma", "law_tolerance"), [(7.0, 0.08), (20.0, 0.04)])
def test_always_sliding_limit_and_its_leading_correction(gamma: float,
                                                         law_tolerance: float) -> None:
    delta = math.pi * (W**2 - 1.0) / (2.0 * W**2 * gamma)
    for velocity in (1e-3, 1e-2):
        mean, info = reference_mean_force(velocity, gamma, W, settle_rtol=1e-9)
        assert info.settled and info.slip_to_stick == 0  # never sticks: always sliding
        deviation = mean / _arcsin_limit(velocity, gamma, W) - 1.0
        assert 0.0 < deviation < 1.5 / gamma**2
        assert deviation / (delta**2 / 2.0) == pytest.approx(1.0, abs=law_tolerance)


def test_budget_stops_the_run() -> None:
    with pytest.raises(BudgetExceeded):
        reference_mean_force(0.1, 1.4, W, max_rhs_evals=2000)


# --------------------------------------------------------------- against mean_force
#: Every 4th figure-4a velocity, all six gammas (60 points); slowest (low V) first so
#: that two workers finish together.
SUBSET = sorted((float(v), g) for g in FIGURE4A_GAMMAS for v in FIGURE4A_VELOCITIES[::4])
#: Reference settings: 30-period blocks settled to 1e-9. 30 is a multiple of 10, the
#: free-oscillation period in drive periods at w = 10, and of short orbit lengths 1-3, 5, 6.
COMPARE = {"settle_rtol": 1e-9, "average_periods": 30}
#: Measured on the full 240-point grid with the reference at its tightest (rtol 1e-10,
#: settle 1e-11): max relative disagreement 3.7e-12, median 3e-15. With the settings
#: above the disagreement (max 4.4e-9, at V = 1e-3) stays below the reference's own
#: estimate of its unsettled tail, so that estimate, doubled, is the per-point bound.
INTEGRATION_FLOOR = 1e-11


def _reference_point(point: tuple[float, float]) -> tuple[float, float]:
    velocity, gamma = point
    mean, info = reference_mean_force(velocity, gamma, W, **COMPARE)
    return mean, info.settle_error


@pytest.fixture(scope="module")
def subset_reference() -> tuple[np.ndarray, np.ndarray]:
    # Two workers: the reference is the slow part of this file. Spawned, not forked:
    # other tests leave gRPC threads in this process, and a fork under them deadlocks.
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        results = pool.map(_reference_point, SUBSET, chunksize=1)
    means, tails = (np.array(col) for col in zip(*results, strict=True))
    return means, tails


def test_mean_force_agrees_with_reference(subset_reference) -> None:
    stickslip = pytest.importorskip("simulators.stickslip")
    ref, tail = subset_reference
    ours = np.array([stickslip.mean_force(v, g, W, rtol=1e-12).value for v, g in SUBSET])
    rel = np.abs(ours - ref) / np.abs(ref)
    bound = 2.0 * tail + INTEGRATION_FLOOR
    worst = int(np.argmax(rel / bound))
    assert np.all(rel <= bound), (SUBSET[worst], ours[worst], ref[worst], rel[worst])
    assert rel.max() < 1e-8


def test_mean_force_error_estimate_covers_true_error(subset_reference) -> None:
    stickslip = pytest.importorskip("simulators.stickslip")
    ref, tail = subset_reference
    for (v, g), r_value, r_tail in zip(SUBSET, ref, tail, strict=True):
        r = stickslip.mean_force(v, g, W, rtol=1e-6)
        slack = (2.0 * r_tail + INTEGRATION_FLOOR) * abs(r_value)  # the reference's own
        assert abs(r.value - r_value) <= r.error + slack, (v, g, r, r_value)


# --------------------------------------------------------------- naive baseline
@pytest.mark.parametrize(("velocity", "gamma"), [(1e-2, 0.7), (0.1, 1.4)])
def test_naive_converges_to_reference(velocity: float, gamma: float) -> None:
    ref, _ = reference_mean_force(velocity, gamma, W, settle_rtol=1e-9)
    errors = [abs(naive_mean_force(velocity, gamma, W, dt=dt, periods=2000) - ref) / ref
              for dt in (1e-3, 1e-4, 1e-5)]
    # First order in dt, with the switching instants quantised to one step: require a
    # clear monotone decrease and at least a factor 30 over two decades.
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < errors[0] / 30.0
    assert errors[2] < 1e-4


def test_naive_grid_matches_pointwise() -> None:
    grid = naive_mean_force_grid(np.array([0.01, 0.1]), np.array([[0.7], [2.8]]), W,
                                 dt=1e-3, periods=100)
    assert grid.shape == (2, 2)
    assert grid[1, 0] == naive_mean_force(0.01, 2.8, W, dt=1e-3, periods=100)


# --------------------------------------------------------------- benchmark smoke
def test_benchmark_quick_writes_json(tmp_path) -> None:
    out = tmp_path / "bench.json"
    proc = subprocess.run(
        [sys.executable, "-m", "simulators.bench", "stickslip", "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert {"grid", "truth", "reference", "methods", "goals", "stress"} <= set(report)
    families = {m["family"] for m in report["methods"]}
    assert {"scipy solve_ivp", "naive"} <= families
    for row in report["methods"]:
        assert {"method", "setting", "max_rel_error", "median_rel_error", "wall_time",
                "status"} <= set(row)
    assert all("case" in s and "status" in s for s in report["stress"])
