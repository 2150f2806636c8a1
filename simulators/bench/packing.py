"""Cost of the packing model's sensor signals, on one core.

``python -m simulators.bench packing [--out FILE.json] [--repeats N]``

The workload of one simulated hour of a pull: the force probe at 1 kS/s for 3600 s, the
lid sensor at 10 S/s for 3600 s, and 60 s of accelerometer at 25.6 kS/s. The pull is
the costliest kind: a bead on the wire, half drive (sawtooth and Gaussian fluctuations
both on), moving for the whole hour (start-up exponentials on every sample). Goal: the
workload under 0.5 s. The steady drag is solved once beforehand (the spring-block
solves are cached and timed apart); the same hour asked in 1 s DAQ blocks is timed too.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np

from simulators.packing import DriveSegment, PackingModel, Pull

GOAL_SECONDS = 0.5
PREP = 4 * 3600.0  # the hour starts after the preparation
CHANNELS = (  # name, rate [S/s], span [s]
    ("force", 1000.0, 3600.0),
    ("lid", 10.0, 3600.0),
    ("accel", 25_600.0, 60.0),
)


def _pin_one_core() -> str:
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return f"pinned to cpu {core}"
    except (AttributeError, OSError):  # not Linux: run where the OS puts us
        return "not pinned"


def _workload(model: PackingModel) -> dict[str, Callable[[], np.ndarray]]:
    pull = Pull(start=PREP, velocity=1e-6, voltage=5.0, bead_diameter=2e-3)
    history = model.history([DriveSegment(0.0, 10.0, 400.0), DriveSegment(PREP, 5.0, 400.0)])
    rates = {name: (rate, span) for name, rate, span in CHANNELS}
    return {
        "force": lambda: model.force(pull, PREP, rates["force"][1], rates["force"][0]),
        "lid": lambda: model.lid(history, PREP, rates["lid"][1], rates["lid"][0]),
        "accel": lambda: model.accel(history, PREP, rates["accel"][1], rates["accel"][0]),
        "force in 1 s blocks": lambda: np.concatenate(
            [model.force(pull, PREP + k, 1.0, 1000.0) for k in range(3600)]),
    }


def _time(fn: Callable[[], np.ndarray]) -> tuple[float, int]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, int(out.size)


def run(repeats: int = 7, seed: int = 0) -> dict[str, object]:
    """Time the workload ``repeats`` times; returns the JSON-ready results."""
    pinning = _pin_one_core()
    t = time.perf_counter()
    model = PackingModel(seed=seed)
    jobs = _workload(model)
    model.signals.steady_force(Pull(start=PREP, velocity=1e-6, voltage=5.0, bead_diameter=2e-3))
    setup = time.perf_counter() - t  # includes the spring-block solves (and JIT warm-up)
    rows: dict[str, dict[str, float]] = {}
    for name, fn in jobs.items():
        first, samples = _time(fn)  # cold: first allocation of the big arrays
        times = [_time(fn)[0] for _ in range(repeats)]
        rows[name] = {"samples": samples, "first": first, "best": min(times),
                      "median": statistics.median(times)}
        rows[name]["ns_per_sample"] = 1e9 * rows[name]["best"] / samples
    total_best = sum(rows[n]["best"] for n, _, _ in CHANNELS)
    total_median = sum(rows[n]["median"] for n, _, _ in CHANNELS)
    return {
        "benchmark": "packing",
        "workload": [{"channel": n, "rate": r, "span": s} for n, r, s in CHANNELS],
        "repeats": repeats,
        "setup_seconds": setup,
        "rows": rows,
        "total_best": total_best,
        "total_median": total_median,
        "goal_seconds": GOAL_SECONDS,
        "goal_met": total_best < GOAL_SECONDS,
        "cpu": pinning,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
    }


def _table(res: dict[str, object]) -> str:
    rows = res["rows"]
    lines = [f"{'channel':<22}{'samples':>10}{'first s':>10}{'best s':>10}{'median s':>10}"
             f"{'ns/sample':>11}"]
    for name, r in rows.items():
        lines.append(f"{name:<22}{r['samples']:>10d}{r['first']:>10.3f}{r['best']:>10.3f}"
                     f"{r['median']:>10.3f}{r['ns_per_sample']:>11.1f}")
    verdict = "met" if res["goal_met"] else "NOT met"
    lines.append(f"{'workload (3 channels)':<22}{'':>10}{'':>10}{res['total_best']:>10.3f}"
                 f"{res['total_median']:>10.3f}")
    lines.append(f"goal < {res['goal_seconds']} s on best: {verdict}; setup (drag solves) "
                 f"{res['setup_seconds']:.2f} s; {res['cpu']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print its table, optionally write JSON; 0 if the goal is met."""
    parser = argparse.ArgumentParser(prog="python -m simulators.bench packing",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", metavar="FILE", help="write the results as JSON")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (default 7)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    res = run(args.repeats, args.seed)
    print("packing benchmark: 1 h force @ 1 kS/s + 1 h lid @ 10 S/s + 60 s accel @ 25.6 kS/s")
    print(_table(res))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(res, fh, indent=2)
        print(f"wrote {args.out}")
    return 0 if res["goal_met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
