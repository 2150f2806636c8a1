"""Accuracy and cost of the spring-block solvers over the paper's figure-4a grid.

``python -m simulators.bench stickslip [--out FILE.json] [--quick]``

Methods: the event-driven solver (``mean_force``) at three tolerances; scipy's
``solve_ivp`` (RK45, DOP853, Radau, LSODA) driving the independent reference integrator
at three tolerances; the naive fixed-step integrator at a few steps. Errors are relative
to ``mean_force`` at its tightest tolerance, itself checked against the reference at its
tightest. Everything runs on one core. Then a stress set of edge cases, each in a forked
child with a time limit so that nothing can hang the benchmark.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from simulators.stickslip.constants import (
    FIGURE4A_GAMMAS,
    FIGURE4A_OMEGA,
    FIGURE4A_VELOCITIES,
)
from simulators.stickslip.naive import naive_mean_force
from simulators.stickslip.reference import BudgetExceeded, reference_mean_force

OURS_RTOLS = (1e-3, 1e-6, 1e-9)
TRUTH_RTOLS = (1e-12, 1e-11, 1e-10)  # tightest the solver accepts is the truth
SCIPY_METHODS = ("RK45", "DOP853", "Radau", "LSODA")
NAIVE_PERIODS = 3000  # the slowest grid point loads its spring in ~1150 periods
GOAL_ERROR, GOAL_TIME, GOAL_SPEEDUP = 1e-6, 1.0, 100.0
#: Names ``mean_force`` might give to a run-length option, for the 10^7-period row.
PERIOD_OPTIONS = ("min_periods", "periods", "n_periods", "average_periods", "max_periods")


@dataclass
class Row:
    """One method configuration over the grid."""

    family: str
    method: str
    setting: str
    wall_time: float = math.nan
    points_done: int = 0
    points: int = 0
    max_rel_error: float = math.nan
    median_rel_error: float = math.nan
    status: str = "ok"
    values: list[float] = field(default_factory=list)

    def public(self) -> dict[str, object]:
        d = dict(self.__dict__)
        d["values"] = [None if math.isnan(x) else x for x in self.values]
        return d


# ----------------------------------------------------------------- isolation
def _child(conn, fn, args, kwargs) -> None:
    try:
        conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # the parent reports whatever went wrong
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"))
    finally:
        conn.close()


def run_limited(fn: Callable, *args, timeout: float, **kwargs) -> tuple[str, object]:
    """Run ``fn`` in a forked child; ("ok", result), ("error", text) or ("timeout", None).

    Fork, not spawn: the child inherits the already compiled kernels.
    """
    ctx = multiprocessing.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args, kwargs), daemon=True)
    proc.start()
    child.close()
    try:
        if parent.poll(timeout):
            return parent.recv()
        return "timeout", None
    except EOFError:
        return "error", f"child died (exit code {proc.exitcode})"
    finally:
        if proc.is_alive():
            proc.kill()
        proc.join()
        parent.close()


# ----------------------------------------------------------------- solvers
def _load_ours():
    try:
        from simulators.stickslip import mean_force
    except ImportError as exc:
        return None, f"mean_force not importable: {exc}"
    return mean_force, ""


def _ours_grid(mean_force, points, rtol: float) -> tuple[list[float], float]:
    start = time.perf_counter()
    values = [float(mean_force(v, g, w, rtol=rtol).value) for v, g, w in points]
    return values, time.perf_counter() - start


def _errors(values: list[float], truth: np.ndarray) -> tuple[float, float]:
    vals = np.asarray(values, float)
    ok = ~np.isnan(vals)
    if not ok.any():
        return math.nan, math.nan
    rel = np.abs(vals[ok] - truth[ok]) / np.maximum(np.abs(truth[ok]), 1e-300)
    return float(rel.max()), float(np.median(rel))


def _scipy_row(method: str, rtol: float, points, budget: float, point_cap: float) -> Row:
    row = Row("scipy solve_ivp", method, f"rtol={rtol:g} atol={rtol * 1e-2:g}",
              points=len(points))
    # Settle the block means no tighter than the integration can resolve them.
    settle = min(max(rtol, 1e-9), 1e-7)
    start = time.perf_counter()
    for v, g, w in points:
        left = budget - (time.perf_counter() - start)
        if left <= 0:
            row.status = "budget exceeded"
            break
        try:
            value, _ = reference_mean_force(
                v, g, w, method=method, rtol=rtol, atol=rtol * 1e-2, settle_rtol=settle,
                max_step=math.inf, max_transient_periods=6000,
                wall_time_limit=min(left, point_cap))
        except BudgetExceeded:
            row.status = "budget exceeded"
            break
        row.values.append(value)
    row.wall_time = time.perf_counter() - start
    row.points_done = len(row.values)
    row.values += [math.nan] * (len(points) - row.points_done)
    return row


def _naive_rows(points, dts, budget: float) -> list[Row]:
    rows, last = [], None
    for dt in dts:
        row = Row("naive", "semi-implicit Euler", f"dt={dt:g} periods={NAIVE_PERIODS}",
                  points=len(points))
        # Fixed step: the cost scales as 1/dt, so a run that cannot fit is not started.
        if last is not None and last[1] * last[0] / dt > budget:
            row.status = f"budget exceeded (estimated {last[1] * last[0] / dt:.0f} s)"
            row.values = [math.nan] * len(points)
            rows.append(row)
            continue
        start = time.perf_counter()
        row.values = [naive_mean_force(v, g, w, dt=dt, periods=NAIVE_PERIODS)
                      for v, g, w in points]
        row.wall_time = time.perf_counter() - start
        row.points_done = len(points)
        last = (dt, row.wall_time)
        rows.append(row)
    return rows


_COLD_CALL = """
import time
from simulators.stickslip import mean_force
start = time.perf_counter()
mean_force(0.1, 1.4, 10.0)
first = time.perf_counter() - start
start = time.perf_counter()
mean_force(0.1, 1.4, 10.0)
print(first - (time.perf_counter() - start))
"""


def _cold_compile_time(timeout: float = 300.0) -> float | str:
    """First-call overhead in a fresh interpreter with an empty numba cache."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        try:
            proc = subprocess.run([sys.executable, "-c", _COLD_CALL], capture_output=True,
                                  text=True, env=env, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return "timeout"
    try:
        return float(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return f"failed: {proc.stderr.strip()[-300:]}"


# ----------------------------------------------------------------- truth
def _reference_grid(points, settle: float, point_cap: float) -> tuple[list[float], list[dict]]:
    values, infos = [], []
    for v, g, w in points:
        try:
            value, info = reference_mean_force(v, g, w, settle_rtol=settle,
                                               wall_time_limit=point_cap)
            values.append(value)
            infos.append({k: info.as_dict()[k] for k in (
                "transient_periods", "settled", "settle_error", "wall_time", "nfev",
                "stick_to_slip", "slip_to_stick", "reversals", "grazings", "zero_pieces")})
        except BudgetExceeded as exc:
            values.append(math.nan)
            infos.append({"status": f"budget exceeded: {exc}"})
    return values, infos


def _disagreement(points, ours: np.ndarray, ref: np.ndarray, top: int = 8) -> dict:
    rel = np.abs(ours - ref) / np.maximum(np.abs(ref), 1e-300)
    ok = ~np.isnan(rel)
    order = np.argsort(np.where(ok, -rel, np.inf))[:top]
    worst = [{"velocity": points[i][0], "gamma": points[i][1], "ours": float(ours[i]),
              "reference": float(ref[i]), "rel_diff": float(rel[i])} for i in order if ok[i]]
    return {"max_rel_diff": float(rel[ok].max()) if ok.any() else math.nan,
            "median_rel_diff": float(np.median(rel[ok])) if ok.any() else math.nan,
            "points_compared": int(ok.sum()), "worst": worst}


# ----------------------------------------------------------------- stress
STRESS = (
    ("V -> 0", 1e-8, 0.5, 10.0),
    ("V large", 10.0, 1.4, 10.0),
    ("gamma = 0, V = 0.1", 0.1, 0.0, 10.0),
    ("gamma = 0, V = 0", 0.0, 0.0, 10.0),
    ("gamma = 1 - 1e-9", 1e-3, 1.0 - 1e-9, 10.0),
    ("gamma = 1 + 1e-9", 1e-3, 1.0 + 1e-9, 10.0),
    ("w = 1, gamma = 0.5", 0.1, 0.5, 1.0),
    ("w = 1, gamma = 2 (unbounded)", 0.1, 2.0, 1.0),
    ("w = 1e-2", 0.1, 0.5, 1e-2),
    ("w = 1e2", 0.01, 7.0, 1e2),
)


def _ours_point(mean_force, v, g, w, kwargs) -> dict:
    start = time.perf_counter()
    r = mean_force(v, g, w, **kwargs)
    return {"value": float(r.value), "error": float(r.error),
            "regime": str(getattr(r.regime, "value", r.regime)),
            "time": time.perf_counter() - start}


def _stress(mean_force, cfg: Settings) -> list[dict]:
    """Edge cases for ``mean_force`` (and the reference, if its cap is > 0)."""
    rows = []
    cases = [(name, v, g, w, {"rtol": 1e-6}) for name, v, g, w in STRESS]
    option = _period_option(mean_force) if mean_force else None
    long_name = f"{cfg.long_run_periods:.0e} drive periods"
    if option:
        cases.append((f"{long_name} ({option}=)", 0.1, 1.4, 10.0,
                      {"rtol": 1e-6, option: cfg.long_run_periods}))
    for name, v, g, w, kwargs in cases:
        row: dict[str, object] = {"case": name, "velocity": v, "gamma": g, "omega": w}
        if mean_force is not None:
            status, result = run_limited(_ours_point, mean_force, v, g, w, kwargs,
                                         timeout=cfg.stress_timeout)
            row["status"] = status
            if status == "ok":
                row.update(result)
                finite = math.isfinite(result["value"]) and math.isfinite(result["error"])
                if not finite:
                    # No finite mean exists when the amplitude grows without bound.
                    unbounded = result["regime"] == "unbounded"
                    row["status"] = "ok (unbounded: no finite mean)" if unbounded else "nan"
            elif status == "error":
                row["detail"] = result
        if cfg.stress_reference_cap > 0 and "unbounded" not in name and option not in kwargs:
            try:
                value, info = reference_mean_force(v, g, w, max_transient_periods=6000,
                                                   wall_time_limit=cfg.stress_reference_cap)
                row["reference"] = value
                row["reference_settled"] = info.settled
            except BudgetExceeded:
                row["reference"] = "budget exceeded"
            except RuntimeError as exc:  # a pinned switching instant, reported not hidden
                row["reference"] = f"error: {exc}"
        rows.append(row)
    if not option:
        rows.append({"case": long_name, "status": "skipped",
                     "detail": "mean_force has no run-length option "
                               f"(looked for {', '.join(PERIOD_OPTIONS)})"})
    return rows


def _period_option(mean_force) -> str | None:
    try:
        params = inspect.signature(mean_force).parameters
    except (TypeError, ValueError):
        return None
    return next((p for p in PERIOD_OPTIONS if p in params), None)


# ----------------------------------------------------------------- report
def _table(rows: list[Row]) -> str:
    head = f"{'method':<28}{'setting':<30}{'max rel err':>12}{'median':>11}{'time [s]':>10}  status"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r.family + ' ' + r.method:<28}{r.setting:<30}{r.max_rel_error:>12.2e}"
                     f"{r.median_rel_error:>11.2e}{r.wall_time:>10.3f}  "
                     f"{r.status} ({r.points_done}/{r.points})")
    return "\n".join(lines)


def _goals(rows: list[Row]) -> dict:
    ours = [r for r in rows if r.family == "ours" and r.max_rel_error <= GOAL_ERROR]
    best_ours = min(ours, key=lambda r: r.wall_time, default=None)
    rivals = [r for r in rows if r.family == "scipy solve_ivp"]
    reaching = [r for r in rivals if r.status == "ok" and r.max_rel_error <= GOAL_ERROR]
    best_rival = min(reaching, key=lambda r: r.wall_time, default=None)
    goals: dict[str, object] = {"error_target": GOAL_ERROR}
    if best_ours is None:
        goals["ours_under_1s"] = "not met: no ours configuration reached the error target"
        return goals
    goals["ours_config"] = best_ours.setting
    goals["ours_time"] = best_ours.wall_time
    goals["ours_under_1s"] = bool(best_ours.wall_time < GOAL_TIME)
    if best_rival is not None:
        speedup = best_rival.wall_time / best_ours.wall_time
        goals["best_scipy"] = f"{best_rival.method} {best_rival.setting}"
        goals["speedup"] = speedup
        goals["speedup_met"] = bool(speedup >= GOAL_SPEEDUP)
    else:
        # None finished within budget at the target: the budget bounds their time below.
        spent = max((r.wall_time for r in rivals), default=math.nan)
        goals["best_scipy"] = "none reached the target within budget"
        goals["speedup_lower_bound"] = spent / best_ours.wall_time
        goals["speedup_met"] = bool(spent / best_ours.wall_time >= GOAL_SPEEDUP)
    return goals


def _pin_one_core() -> None:
    """One core for every timing: pin the process and numba's thread pool."""
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):
        pass


@dataclass(frozen=True)
class Settings:
    """What a run covers: the full benchmark or the quick smoke run."""

    gammas: tuple[float, ...]
    velocities: tuple[float, ...]
    scipy_rtols: tuple[float, ...]
    naive_dts: tuple[float, ...]
    budget: float  # seconds per scipy or naive configuration
    point_cap: float  # seconds per scipy point
    reference_settle: float
    stress_timeout: float
    stress_reference_cap: float
    long_run_periods: int  # the "long run" stress row

    def points(self) -> list[tuple[float, float, float]]:
        return [(v, g, FIGURE4A_OMEGA) for g in self.gammas for v in self.velocities]


FULL = Settings(
    gammas=tuple(FIGURE4A_GAMMAS), velocities=tuple(float(v) for v in FIGURE4A_VELOCITIES),
    scipy_rtols=(1e-4, 1e-7, 1e-10), naive_dts=(1e-2, 1e-3, 1e-4, 1e-5), budget=180.0,
    point_cap=60.0, reference_settle=1e-11, stress_timeout=120.0, stress_reference_cap=60.0,
    long_run_periods=10**7)
QUICK = Settings(
    gammas=(0.4, 2.8), velocities=tuple(float(v) for v in FIGURE4A_VELOCITIES[[25, 39]]),
    scipy_rtols=(1e-4,), naive_dts=(1e-2, 1e-3), budget=1.0, point_cap=1.0,
    reference_settle=1e-8, stress_timeout=20.0, stress_reference_cap=0.0,
    long_run_periods=10**4)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m simulators.bench stickslip",
                                description=__doc__.splitlines()[0])
    p.add_argument("--out", help="write the results as JSON to this file")
    p.add_argument("--quick", action="store_true", help="reduced grid and budgets (smoke)")
    p.add_argument("--budget", type=float, help="seconds per scipy/naive configuration")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    _pin_one_core()
    cfg = QUICK if args.quick else FULL
    points = cfg.points()
    budget = args.budget or cfg.budget
    report: dict[str, object] = {
        "grid": {"omega": FIGURE4A_OMEGA, "points": len(points), "quick": args.quick,
                 "gammas": sorted({g for _, g, _ in points}),
                 "velocities": sorted({v for v, _, _ in points})},
        "machine": {"python": platform.python_version(), "cpu": platform.processor(),
                    "cores_used": 1},
    }
    rows: list[Row] = []

    mean_force, why = _load_ours()
    print(f"stickslip benchmark: {len(points)} points, one core")
    ref_values, ref_infos = _reference_grid(points, cfg.reference_settle, 4 * cfg.point_cap)
    ref = np.asarray(ref_values, float)
    truth, truth_name = ref, "reference (DOP853 rtol 1e-10); mean_force unavailable"
    if mean_force is None:
        print(why)
        report["ours"] = why
    else:
        start = time.perf_counter()
        mean_force(*points[0])  # first call compiles
        first = time.perf_counter() - start
        start = time.perf_counter()
        mean_force(*points[0])
        # With numba's on-disk cache warm this is mostly loading; the cold figure compiles.
        report["compile_time_warm_cache"] = first - (time.perf_counter() - start)
        if not args.quick:
            report["compile_time_cold"] = _cold_compile_time()
        print(f"first-call overhead: {report['compile_time_warm_cache']:.2f} s (warm cache), "
              f"cold: {report.get('compile_time_cold', 'not measured in --quick')}")
        for rtol in TRUTH_RTOLS:
            try:
                values, _ = _ours_grid(mean_force, points, rtol)
            except (ValueError, RuntimeError):
                continue
            truth, truth_name = np.asarray(values), f"mean_force rtol={rtol:g}"
            break
        for rtol in OURS_RTOLS:
            row = Row("ours", "mean_force", f"rtol={rtol:g}", points=len(points))
            status, result = run_limited(_ours_grid, mean_force, points, rtol,
                                         timeout=max(60.0, budget))
            if status == "ok":
                row.values, row.wall_time = result
                row.points_done = len(points)
            else:
                row.status, row.values = f"{status}: {result}", [math.nan] * len(points)
            rows.append(row)
        report["truth_vs_reference"] = _disagreement(points, truth, ref)
    report["truth"] = truth_name
    report["reference"] = {"values": ref_values, "info": ref_infos}

    for method in SCIPY_METHODS:
        for rtol in cfg.scipy_rtols:
            rows.append(_scipy_row(method, rtol, points, budget, cfg.point_cap))
            print(f"  scipy {method} rtol={rtol:g}: {rows[-1].wall_time:.1f} s "
                  f"{rows[-1].status}", flush=True)
    rows += _naive_rows(points, cfg.naive_dts, budget)
    for r in rows:
        r.max_rel_error, r.median_rel_error = _errors(r.values, truth)

    table = _table(rows)
    print(f"errors relative to: {truth_name}")
    print(table)
    if "truth_vs_reference" in report:
        d = report["truth_vs_reference"]
        print(f"truth vs reference: max rel diff {d['max_rel_diff']:.2e}, "
              f"median {d['median_rel_diff']:.2e} over {d['points_compared']} points")
    report["methods"] = [r.public() for r in rows]
    report["goals"] = _goals(rows)
    print("goals:", json.dumps(report["goals"], indent=1))
    report["stress"] = _stress(mean_force, cfg)
    for s in report["stress"]:
        print("  stress:", json.dumps({k: v for k, v in s.items() if k != "detail"}))
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1, default=str)
        print(f"wrote {args.out}")
    return 0
