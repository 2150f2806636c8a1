"""Soak: the daemon through weeks of simulated rig time with faults injected at random.

``python -m rig.bench soak [--jobs 20] [--seed 1] [--fault-every 3] [--out FILE.json]``

A daemon on the simulated rig (a child process, `rig.bench.soakd`, with a seeded fault
injector inside) is given a queue of protocols (each about a day of rig time: a long
preparation and a sweep of pulls) and runs them with ``--on-failure continue``. From
outside, the benchmark polls ``GET /api/status`` back to back and samples the daemon's
resident memory, threads and open file descriptors once a second (``/proc``). It
reports the peak memory over time, threads and descriptors at start and end, status
latency overall and while a fault is injected, and every job's final state, which must
be one of the documented ones (done, faulted, aborted, cancelled).
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

FINISHED = {"done", "faulted", "aborted", "cancelled"}

PROTOCOL = """\
protocol: soak-{n:02d}
seed: {n}
steps:
  - prepare: {{vibration: 100 %, duration: {prep_h} h, record: {{lid: {{stats: 1 min}}}}}}
  - tare: {{}}
  - sweep:
      over: {{vibration: [0 %, 100 %], velocity: [30 um/s, 100 um/s, 330 um/s, 1 mm/s]}}
      order: shuffled
      each:
        - pull: {{intruder: wire, distance: 8 mm, return: true, settle: 10 s,
                 record: {{force: auto, lid: auto, accel: 1 s every 1 min}}}}
on_fault: {{link_lost: suspend, overload: skip_unit, stage_fault: skip_unit,
           accel_out_of_band: suspend, lid_jump: skip_unit, default: retry, retries: 1}}
interlocks: {{accel_rms: {{min: 0.2 g}}, lid_jump: 0.5 mm, settle: 30 s}}
"""


def _proc(pid: int) -> dict[str, float]:
    """Resident memory [MB], threads and open descriptors of a process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text()
    rss = next(int(line.split()[1]) for line in status.splitlines()
               if line.startswith("VmRSS:"))
    return {"rss_mb": rss / 1024.0, "threads": len(os.listdir(f"/proc/{pid}/task")),
            "fds": len(os.listdir(f"/proc/{pid}/fd"))}


class Poller(threading.Thread):
    """GET /api/status back to back; (wall, seconds) of every answer."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(daemon=True)
        self.host, self.port = host, port
        self.samples: list[tuple[float, float]] = []
        self.errors = 0
        self.stop = threading.Event()

    def run(self) -> None:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=10)
        while not self.stop.is_set():
            t = time.perf_counter()
            try:
                conn.request("GET", "/api/status")
                conn.getresponse().read()
            except (OSError, http.client.HTTPException):
                self.errors += 1
                conn.close()
                conn = http.client.HTTPConnection(self.host, self.port, timeout=10)
                time.sleep(0.05)
                continue
            self.samples.append((time.time(), time.perf_counter() - t))
            time.sleep(0.02)


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def run_soak(jobs: int, seed: int, every_s: float, folder: Path) -> dict[str, Any]:
    state = folder / "state"
    fault_log = folder / "faults.jsonl"
    protos = []
    for n in range(jobs):
        p = folder / f"soak-{n:02d}.yaml"
        p.write_text(PROTOCOL.format(n=n, prep_h=20), encoding="utf-8")
        protos.append(p)
    env = {**os.environ, "SONORIG_STATE_DIR": str(state)}
    daemon = subprocess.Popen(
        [sys.executable, "-m", "rig.bench.soakd", str(fault_log), str(seed), str(every_s),
         "--", "--sim", "--state-dir", str(state), "--port", "0", "--on-failure",
         "continue", "--log-level", "WARNING"],
        stdout=subprocess.DEVNULL, stderr=open(folder / "daemon.log", "w"), env=env)
    try:
        info_file = state / "daemon.json"
        end = time.monotonic() + 120
        while not info_file.exists():
            if daemon.poll() is not None or time.monotonic() > end:
                log = (folder / "daemon.log").read_text()
                raise RuntimeError(f"the daemon did not start: {log}")
            time.sleep(0.1)
        info = json.loads(info_file.read_text())
        start = _proc(daemon.pid)
        from rig.daemon.client import Client

        client = Client.find(state)
        rig_s = 0.0
        for p in protos:
            job = client.post("/api/jobs", {"protocol": str(p.resolve())})
            rig_s += float(job["estimated_s"])
        poller = Poller("127.0.0.1", int(info["port"]))
        poller.start()
        series: list[dict[str, float]] = []
        t0 = time.time()
        while True:
            series.append({"t": time.time() - t0, **_proc(daemon.pid)})
            listing = client.get("/api/jobs?limit=1000")
            if not listing["active"]:
                break
            time.sleep(1.0)
        wall = time.time() - t0
        poller.stop.set()
        poller.join(15)
        finish = _proc(daemon.pid)
        history = client.get("/api/jobs?limit=1000")["history"]
    finally:
        daemon.terminate()
        daemon.wait(60)
    windows = []
    open_at: dict[str, float] = {}
    for line in fault_log.read_text().splitlines() if fault_log.exists() else []:
        rec = json.loads(line)
        if rec["event"] == "inject":
            open_at[rec["fault"]] = rec["wall"]
        elif rec["event"] == "mend" and rec["fault"] in open_at:
            windows.append((open_at.pop(rec["fault"]), rec["wall"]))
    during = [dt for w, dt in poller.samples if any(a <= w <= b for a, b in windows)]
    every = [dt for _, dt in poller.samples]
    states: dict[str, int] = {}
    for j in history:
        states[j["status"]] = states.get(j["status"], 0) + 1
    return {
        "jobs": jobs, "rig_time_h": rig_s / 3600.0, "wall_s": wall,
        "faults_injected": len(windows), "fault_seed": seed,
        "rss_mb": {"start": start["rss_mb"], "end": finish["rss_mb"],
                   "peak": max(s["rss_mb"] for s in series),
                   "series": [(round(s["t"]), round(s["rss_mb"], 1)) for s in series]},
        "threads": {"start": start["threads"], "end": finish["threads"],
                    "max": max(s["threads"] for s in series)},
        "fds": {"start": start["fds"], "end": finish["fds"],
                "max": max(s["fds"] for s in series)},
        "status_ms": {"n": len(every), "p50": 1e3 * _pct(every, 0.5),
                      "p99": 1e3 * _pct(every, 0.99), "max": 1e3 * max(every or [0]),
                      "during_faults_n": len(during),
                      "during_faults_p99": 1e3 * _pct(during, 0.99),
                      "errors": poller.errors},
        "job_states": states,
        "not_done": [{"id": j["id"], "status": j["status"], "reason": j["reason"]}
                     for j in history if j["status"] != "done"],
        "every_job_documented": all(j["status"] in FINISHED for j in history)
        and len(history) == jobs,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rig.bench soak", description=__doc__)
    p.add_argument("--jobs", type=int, default=20)
    p.add_argument("--seed", type=int, default=1, help="seed of the fault injector")
    p.add_argument("--fault-every", type=float, default=3.0,
                   help="mean wall seconds between injected faults")
    p.add_argument("--out", type=Path, default=None, help="also write the figures as JSON")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="sonorig-soak-") as tmp:
        result = run_soak(args.jobs, args.seed, args.fault_every, Path(tmp))
    shown = {k: v for k, v in result.items()}
    shown["rss_mb"] = {k: v for k, v in result["rss_mb"].items() if k != "series"}
    print(json.dumps(shown, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=1), encoding="utf-8")
    return 0 if result["every_job_documented"] else 1


if __name__ == "__main__":
    sys.exit(main())
