"""Wall time and peak memory of a whole protocol on the simulated rig.

``python -m rig.bench campaign [--protocol protocols/paper-wire.yaml] [--seed N] [--order-seed N]
[--out FILE.json]``

Runs ``rig run PROTOCOL --sim`` in a child process (so its peak resident memory is the
child's own, from getrusage), then reads the journal and the run file for the rig time
that passed and the units done. Goals (issue 4): paper-wire (about 400 h of rig time) at
least 10,000 times faster than real time, and a peak memory under 500 MB whatever the
run length.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rig.storage import Journal, open_run
from rig.storage.schema import Units

GOAL_SPEEDUP = 10_000.0
GOAL_PEAK_MB = 500.0


def run_campaign(protocol: Path, out: Path, seed: int,
                 order_seed: int | None = None) -> dict[str, Any]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    argv = [sys.executable, "-m", "rig.cli", "run", str(protocol), "--sim",
            "--sim-seed", str(seed), "--out", str(out)]
    if order_seed is not None:
        argv += ["--seed", str(order_seed)]
    t = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t
    peak_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if proc.returncode != 0:
        raise RuntimeError(f"rig run exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    (run_file,) = sorted(out.glob("*.h5"))
    journal = Journal(run_file.with_name(run_file.stem + ".journal.jsonl"))
    rig_s = max(float(r.get("t_s", 0.0)) for r in journal.records())
    with open_run(run_file) as f:
        units = len(f[Units.PATH])
    start = next((r for r in journal.records() if r.get("event") == "run_started"), {})
    size = run_file.stat().st_size
    return {"protocol": str(protocol), "wall_s": wall, "rig_s": rig_s,
            "speedup": rig_s / wall, "units": units, "done": len(journal.done()),
            "peak_rss_mb": peak_kb / 1024.0, "peak_rss_note": (
                "max over this process's children" if before < peak_kb else
                "not above an earlier child's peak"), "run_file_mb": size / 1e6,
            "sim_seed": seed, "order_seed": start.get("seed", order_seed)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rig.bench campaign",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--protocol", type=Path, default=Path("protocols/paper-wire.yaml"))
    parser.add_argument("--seed", type=int, default=0,
                        help="the simulated rig's noise seed (rig run --sim-seed; default 0)")
    parser.add_argument("--order-seed", type=int, default=None,
                        help="the shuffled order's seed (rig run --seed; default: the "
                             "protocol's, else one drawn and printed)")
    parser.add_argument("--out", help="write the figures as JSON to this file")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        r = run_campaign(args.protocol, Path(tmp), args.seed, args.order_seed)
    print(f"{r['protocol']}: {r['units']} units ({r['done']} done), rig time "
          f"{r['rig_s'] / 3600:.1f} h in {r['wall_s']:.1f} s wall: {r['speedup']:,.0f}x "
          f"real time (goal {GOAL_SPEEDUP:,.0f}x: "
          f"{'met' if r['speedup'] >= GOAL_SPEEDUP else 'MISSED'}); peak memory "
          f"{r['peak_rss_mb']:.0f} MB (goal < {GOAL_PEAK_MB:.0f} MB: "
          f"{'met' if r['peak_rss_mb'] < GOAL_PEAK_MB else 'MISSED'}); run file "
          f"{r['run_file_mb']:.1f} MB; --seed {r['sim_seed']} --order-seed {r['order_seed']}")
    if args.out:
        r.update(python=platform.python_version(), machine=platform.machine())
        Path(args.out).write_text(json.dumps(r, indent=2), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
