"""Samples per second of the acquisition-to-HDF5 path, and the memory of a long run.

``python -m rig.bench acquisition [--out FILE.json] [--rig-seconds S]
[--blocks 0.1,1,10] [--compression lzf,gzip1,none] [--memory-hours H]``

Workload: DAQ Blocks as the engine gets them (force at 1612.9 S/s, lid at 100 S/s,
calibrated float64 values quantised like a 16-bit ADC, a stick-slip-like force) go
through `Recorder` into a `RunFile` on local disk, with `maybe_flush` after every block
(at least one flush per second of wall time) and a unit boundary every 600 s of rig time.
Two Recorders per unit, as a pull step would have: the stored channels and the 1 s block
statistics of both sensors.

- raw: force raw + lid raw, + stats of both;
- decimated: force decimated to 10 S/s (what "auto" gives at 10 um/s) with min/max,
  lid raw, + stats of both.

The figure is hardware samples consumed (force + lid) per second of wall time, one core.
Goal: >= 5 M samples/s. The long-run memory test writes H hours of rig time (raw, the
worst case) in a child process and samples its resident set size along the way: it must
stay flat, not grow with the run length.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from drivers.roles import Block
from rig.acquisition import Record, Recorder
from rig.storage import RunFile, RunMeta
from rig.storage.schema import phase_prefix

GOAL = 5e6  # samples/s
FORCE_HZ, LID_HZ = 1612.9, 100.0
UNIT_S = 600.0  # rig seconds per unit
POOL_S = 60.0  # seconds of distinct signal, cycled


def _signal(seconds: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Force (N) and lid (m) as a 16-bit DAQ would deliver them, calibrated."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FORCE_HZ)
    t = np.arange(n) / FORCE_HZ
    saw = 0.05 * ((t * 0.7) % 1.0)  # stick-slip-like loading and drops
    force = 0.3 + saw + rng.normal(0, 0.002, n)
    lsb_f = 2 * 10.0 / 65536 * 0.1  # +-10 V range, 0.1 N/V
    force = np.round(force / lsb_f) * lsb_f
    m = int(seconds * LID_HZ)
    lid = 0.013 + 1e-6 * np.sin(np.arange(m) / 50.0) + rng.normal(0, 2e-7, m)
    lsb_l = 2 * 10.0 / 65536 * 1e-3
    lid = np.round(lid / lsb_l) * lsb_l
    return force, lid


def _lid_taken(n_force: int) -> int:
    """Lid samples taken by the time n_force force samples were (drivers.daq's rule)."""
    return math.floor(n_force / FORCE_HZ * LID_HZ + 1e-6)


def _policies(mode: str) -> list[tuple[str, dict[str, Record]]]:
    stored = ({"force": Record("raw"), "lid": Record("raw")} if mode == "raw" else
              {"force": Record("decimate", rate_hz=10.0), "lid": Record("raw")})
    stats = {"force": Record("stats", interval_s=1.0), "lid": Record("stats", interval_s=1.0)}
    return [(phase_prefix("pull"), stored), (phase_prefix("pull_stats"), stats)]


def run_once(path: Path, mode: str, compression: str, block_s: float, rig_seconds: float,
             pool: tuple[np.ndarray, np.ndarray], rss: list[tuple[float, int]] | None = None
             ) -> dict[str, Any]:
    """Write rig_seconds of data; returns wall time, samples and file size."""
    meta = RunMeta(run_id="bench", protocol_name="bench", protocol_text="bench\n",
                   compression=compression)
    rates = {"force": FORCE_HZ, "lid": LID_HZ}
    force, lid_pool = pool
    nf = max(1, round(block_s * FORCE_HZ))
    pieces = [force[i : i + nf] for i in range(0, len(force) - nf + 1, nf)]
    run = RunFile.create(path, meta)
    samples = 0
    t_rig = 0.0  # exact block starts from sample counts, as the DAQ stamps them
    n_force = 0
    k = 0
    t0 = time.perf_counter()
    unit_i = 0
    while t_rig < rig_seconds:
        u = run.unit(f"u{unit_i:05d}", {"velocity_m_s": 1e-5})
        recs = [Recorder(u, pol, rates, velocity_m_s=1e-5, prefix=pre)
                for pre, pol in _policies(mode)]
        unit_end = t_rig + UNIT_S
        while t_rig < unit_end and t_rig < rig_seconds:
            f = pieces[k % len(pieces)]
            k += 1
            la, lb = _lid_taken(n_force), _lid_taken(n_force + len(f))
            lid = lid_pool.take(np.arange(la, lb), mode="wrap")
            b = Block(start_s=t_rig, duration_s=len(f) / FORCE_HZ, rates=rates, force=f,
                      lid=lid)
            for r in recs:
                r.feed(b)
            samples += len(f) + len(lid)
            n_force += len(f)
            t_rig = n_force / FORCE_HZ
            run.maybe_flush()
        for r in recs:
            r.close()
        u.end("done", {})
        unit_i += 1
        if rss is not None:
            rss.append((t_rig, _rss_bytes()))
    run.close("done", "benchmark", {"units": unit_i})
    wall = time.perf_counter() - t0
    return {"mode": mode, "compression": compression, "block_s": block_s,
            "rig_seconds": t_rig, "samples": samples, "wall_s": wall,
            "samples_per_s": samples / wall, "units": unit_i,
            "file_bytes": path.stat().st_size,
            "bytes_per_sample": path.stat().st_size / samples}


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _peak_rss_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return 0


def memory_child(hours: float, compression: str) -> dict[str, Any]:
    pool = _signal(POOL_S)
    rss: list[tuple[float, int]] = []
    with tempfile.TemporaryDirectory() as d:
        res = run_once(Path(d) / "long.h5", "raw", compression, 1.0, hours * 3600.0, pool,
                       rss)
    q = len(rss) // 4
    early = max(r for _, r in rss[: max(q, 1)])
    late = max(r for _, r in rss[3 * q :])
    return {"rig_hours": hours, "compression": compression, "units": res["units"],
            "file_bytes": res["file_bytes"], "wall_s": res["wall_s"],
            "rss_first_quarter_max_bytes": early, "rss_last_quarter_max_bytes": late,
            "rss_growth_bytes": late - early, "peak_rss_bytes": _peak_rss_bytes(),
            "rss_trace": [(round(t), r) for t, r in rss[:: max(1, len(rss) // 20)]]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.bench acquisition")
    ap.add_argument("--out", help="write the figures as JSON to this file")
    ap.add_argument("--rig-seconds", type=float, default=3600.0,
                    help="rig time written per measurement (default 1 h)")
    ap.add_argument("--blocks", default="0.1,1,10", help="block lengths, s")
    ap.add_argument("--compression", default="lzf,gzip1,none")
    ap.add_argument("--memory-hours", type=float, default=24.0,
                    help="rig hours of the long-run memory test (0: skip)")
    ap.add_argument("--dir", help="where to write the files (default: a temporary dir)")
    ap.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.memory_child:
        print(json.dumps(memory_child(a.memory_hours, a.compression.split(",")[0])))
        return 0
    pool = _signal(POOL_S)
    rows = []
    with tempfile.TemporaryDirectory(dir=a.dir) as d:
        for comp in a.compression.split(","):
            for mode in ("raw", "decimated"):
                for bs in (float(x) for x in a.blocks.split(",")):
                    p = Path(d) / f"{comp}-{mode}-{bs}.h5"
                    rows.append(run_once(p, mode, comp, bs, a.rig_seconds, pool))
                    p.unlink()
    print(f"acquisition -> HDF5, {a.rig_seconds:.0f} s of rig time per row, "
          f"goal {GOAL / 1e6:.0f} M samples/s (force {FORCE_HZ} + lid {LID_HZ} S/s)")
    print(f"{'compression':>11} {'mode':>10} {'block s':>8} {'M samples/s':>12} "
          f"{'x real time':>12} {'bytes/sample':>13} {'goal':>5}")
    for r in rows:
        x_rt = r["rig_seconds"] / r["wall_s"]
        print(f"{r['compression']:>11} {r['mode']:>10} {r['block_s']:>8g} "
              f"{r['samples_per_s'] / 1e6:>12.2f} {x_rt:>12.0f} "
              f"{r['bytes_per_sample']:>13.3f} {'ok' if r['samples_per_s'] >= GOAL else 'LOW':>5}")
    mem = None
    if a.memory_hours > 0:
        comp = a.compression.split(",")[0]
        out = subprocess.run([sys.executable, "-m", "rig.bench", "acquisition",
                              "--memory-child", "--memory-hours", str(a.memory_hours),
                              "--compression", comp], capture_output=True, text=True,
                             check=True)
        mem = json.loads(out.stdout)
        print(f"long run: {a.memory_hours:g} h of raw force+lid ({comp}, {mem['units']} units, "
              f"{mem['file_bytes'] / 1e6:.0f} MB) in {mem['wall_s']:.1f} s; resident set "
              f"max {mem['rss_first_quarter_max_bytes'] / 1e6:.1f} MB in the first quarter, "
              f"{mem['rss_last_quarter_max_bytes'] / 1e6:.1f} MB in the last, peak "
              f"{mem['peak_rss_bytes'] / 1e6:.1f} MB")
    if a.out:
        Path(a.out).write_text(json.dumps({
            "benchmark": "acquisition", "goal_samples_per_s": GOAL, "rows": rows,
            "memory": mem, "python": platform.python_version(),
            "machine": platform.machine(), "cpu_count": os.cpu_count()}, indent=2))
    return 0
