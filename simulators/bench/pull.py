"""Wall time of a one-hour pull on the simulated rig, driven through the real drivers.

``python -m simulators.bench.pull [--out FILE.json] [--block-s 1,10] [--hours 1]
[--velocity 1e-5]``

Workload, per block size: start a `SimulatedRig` (virtual clock), configure the
generator, start the DAQ (force 1 kS/s requested, coerced by the NI 9237 to 1612.9 S/s;
lid 100 S/s), tare, vibrate at the maximal drive, home, pull at V for the whole time
reading blocks of ``block-s`` virtual seconds; every virtual minute a second DAQ task
takes a 1 s accelerometer snapshot at 25.6 kS/s; then the safe state. Goal: < 1 s of
wall time for the hour. Where the time goes: the physics (the DAQ's sample source, per
sensor, timed inside the server), and the rest, which is the drivers, `nidaqmx`, gRPC
and the simulated servers' scaling. The rig serves from threads of this process, so
client and server share one GIL.

This module imports the drivers: benchmarks, like tests, sit above both layers.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections import defaultdict
from typing import Any

from drivers.daq import DaqConfig, NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.zaber import StageConfig, ZaberStage
from simulators.simrig import SimulatedRig, driver_sections

GOAL_S = 1.0
RATES = {"force": 1000.0, "lid": 100.0, "accel": 25_600.0}


def _timed_source(rig: SimulatedRig, spent: dict[str, float]) -> None:
    """Wrap the physics' `samples` so the seconds per sensor role are counted."""
    inner = rig.physics.samples
    roles = {v: k for k, v in rig.physics.channels.items()}

    def samples(physical_channel: str, kind: str, first: int, count: int, rate: float) -> Any:
        t = time.perf_counter()
        try:
            return inner(physical_channel, kind, first, count, rate)
        finally:
            spent[roles.get(physical_channel, "other")] += time.perf_counter() - t

    rig.physics.samples = samples  # type: ignore[method-assign]


def run_pull(block_s: float, hours: float, velocity: float) -> dict[str, Any]:
    """One pull; wall seconds per phase and per physics sensor."""
    phases: dict[str, float] = {}
    physics: dict[str, float] = defaultdict(float)
    t_all = time.perf_counter()
    with SimulatedRig() as rig:
        _timed_source(rig, physics)
        ep = rig.endpoints()
        main = driver_sections(ep, rig.config, rates=RATES, sensors=("force", "lid"))
        snap = driver_sections(ep, rig.config, rates=RATES, sensors=("accel",))
        gen = Generator33500(GeneratorConfig.from_dict(main["generator"]))
        stage = ZaberStage(StageConfig.from_dict(main["stage"]))
        daq = NiDaq(DaqConfig.from_dict(main["daq"]))
        accel = NiDaq(DaqConfig.from_dict(snap["daq"]))
        blocks = samples = 0
        try:
            t = time.perf_counter()
            gen.configure()
            rate = daq.start()["force"]
            daq.tare(round(rate))
            gen.set_drive(main["generator"]["max_drive_vpp"])
            gen.output(True)
            stage.home()
            while stage.is_busy():
                daq.read_block(round(rate / 10))
            stage.move_velocity(velocity)
            phases["setup (connect, tare, home)"] = time.perf_counter() - t
            n = round(block_s * rate)
            t_start = rig.clock.now()
            next_snap = t_start
            t_read = t_snap = 0.0
            while rig.clock.now() - t_start < hours * 3600.0 - 1e-9:
                if rig.clock.now() >= next_snap:
                    t = time.perf_counter()
                    a_rate = accel.start()["accel"]
                    b = accel.read_block(round(a_rate))
                    accel.stop()
                    assert b.accel is not None
                    samples += b.accel.values.size
                    next_snap += 60.0
                    t_snap += time.perf_counter() - t
                t = time.perf_counter()
                block = daq.read_block(n)
                t_read += time.perf_counter() - t
                blocks += 1
                samples += sum(a.size for a in (block.force, block.lid) if a is not None)
            phases["pull: force+lid blocks"] = t_read
            phases["pull: accelerometer snapshots"] = t_snap
            t = time.perf_counter()
            pull = rig.physics.pull_at(rig.clock.now())
            travel = stage.position()
            stage.stop()
            gen.safe_state()
            phases["stop, safe state"] = time.perf_counter() - t
        finally:
            t = time.perf_counter()
            for d in (daq, accel):
                d.safe_state()
            gen.close()
            stage.safe_state()
            stage.close()
    phases["teardown (servers stop)"] = time.perf_counter() - t
    total = time.perf_counter() - t_all
    loop = phases["pull: force+lid blocks"] + phases["pull: accelerometer snapshots"]
    return {
        "block_s": block_s, "hours": hours, "velocity_m_s": velocity,
        "wall_s": total, "pull_loop_s": loop, "blocks": blocks, "samples": samples,
        "travel_m": travel, "steady_force_n": rig.model.signals.steady_force(pull)
        if pull is not None else None,
        "phases_s": phases, "physics_s": dict(physics),
        "physics_total_s": sum(physics.values()),
    }


def _table(results: list[dict[str, Any]]) -> str:
    lines = [f"{'block':>7} {'wall s':>8} {'loop s':>8} {'physics s':>10} "
             f"{'force':>7} {'lid':>7} {'accel':>7} {'other s':>8} {'blocks':>7} goal"]
    for r in results:
        ph = r["physics_s"]
        lines.append(
            f"{r['block_s']:>6g}s {r['wall_s']:>8.3f} {r['pull_loop_s']:>8.3f} "
            f"{r['physics_total_s']:>10.3f} {ph.get('force', 0):>7.3f} {ph.get('lid', 0):>7.3f} "
            f"{ph.get('accelerometer', 0):>7.3f} "
            f"{r['wall_s'] - r['physics_total_s']:>8.3f} {r['blocks']:>7} "
            f"{'met' if r['wall_s'] < GOAL_S else 'MISSED'}")
    lines.append("phases (s), last run: " + ", ".join(
        f"{k} {v:.3f}" for k, v in results[-1]["phases_s"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simulators.bench.pull",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", help="write the figures as JSON to this file")
    parser.add_argument("--block-s", default="1,10",
                        help="comma-separated block lengths in virtual seconds (default 1,10)")
    parser.add_argument("--hours", type=float, default=1.0, help="pull duration (default 1)")
    parser.add_argument("--velocity", type=float, default=1e-5, help="m/s (default 1e-5)")
    args = parser.parse_args(argv)
    try:
        blocks = [float(x) for x in args.block_s.split(",")]
    except ValueError:
        parser.error(f"--block-s must be numbers separated by commas, not {args.block_s!r}")
    if not all(b > 0 for b in blocks) or not args.hours > 0:
        parser.error("block lengths and hours must be positive")
    results = [run_pull(b, args.hours, args.velocity) for b in blocks]
    print(f"one {args.hours:g} h pull at V = {args.velocity:g} m/s through the drivers "
          f"(goal < {GOAL_S:g} s wall)")
    print(_table(results))
    if args.out:
        report = {"benchmark": "pull", "goal_wall_s": GOAL_S, "python": platform.python_version(),
                  "machine": platform.machine(), "results": results}
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
