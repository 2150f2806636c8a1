"""The daemon under load: status latency while acquiring, and acquisition throughput
with and without dashboards.

``python -m rig.bench.daemon [--repeats N] [--out FILE.json]``

A daemon on the simulated rig (a child process, as in use) runs a raw-recording sweep
(force and lid raw, accelerometer snapshots) at the simulated DAQ's full speed: the
simulated clock moves as fast as the engine reads, so acquisition is CPU-bound and any
load the daemon adds shows as a drop in rig seconds per wall second.

- throughput: stored force samples per wall second of the job and per CPU second of the
  daemon process (the figure that other load on a shared machine does not move), with no
  dashboard and with three SSE clients reading /api/stream; runs alternate, N each;
- latency: GET /api/status from a client polling back to back (on its own thread)
  while a job acquires, with three dashboards connected; p50, p99, max.

Goal: p99 < 20 ms; no measurable throughput drop with three dashboards.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

PROTOCOL = """\
protocol: bench
seed: 1
steps:
  - home: {}
  - sweep:
      over: {velocity: [20 um/s, 30 um/s, 40 um/s, 50 um/s, 60 um/s, 70 um/s, 80 um/s, 90 um/s]}
      each:
        - pull: {intruder: wire, distance: 6 mm, settle: 1 s, vibration: 50 %, return: true,
                 record: {force: raw, lid: raw, accel: 1 s every 20 s}}
"""


class Dashboard(threading.Thread):
    """An SSE client that reads the stream as a browser would, counting events."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(daemon=True)
        self.host, self.port = host, port
        self.events = 0
        self.stop = threading.Event()

    def run(self) -> None:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        conn.request("GET", "/api/stream")
        resp = conn.getresponse()
        try:
            while not self.stop.is_set():
                line = resp.fp.readline()
                if not line:
                    return
                if line.startswith(b"event:"):
                    self.events += 1
        except OSError:
            return
        finally:
            conn.close()


class Poller(threading.Thread):
    def __init__(self, host: str, port: int) -> None:
        super().__init__(daemon=True)
        self.host, self.port = host, port
        self.latencies: list[float] = []
        self.stop = threading.Event()

    def run(self) -> None:
        conn = http.client.HTTPConnection(self.host, self.port, timeout=5)
        while not self.stop.is_set():
            t0 = time.perf_counter()
            conn.request("GET", "/api/status")
            resp = conn.getresponse()
            resp.read()
            self.latencies.append(time.perf_counter() - t0)
        conn.close()


def _force_samples(run_file: str) -> int:
    from rig.storage import open_run

    n = 0
    with open_run(run_file) as f:
        def visit(name: str, obj: Any) -> None:
            nonlocal n
            if name.endswith("pull_force") and hasattr(obj, "shape"):
                n += int(obj.shape[0])
        f.visititems(visit)
    return n


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _one_job(d: Any, proto: Path, dashboards: int, poll: bool) -> dict[str, Any]:
    host, port = "127.0.0.1", d.info["port"]
    dash = [Dashboard(host, port) for _ in range(dashboards)]
    for x in dash:
        x.start()
    time.sleep(0.3)
    poller = Poller(host, port) if poll else None
    if poller is not None:
        poller.start()
    cpu0 = _cpu_s(d.proc.pid)
    job = d.client.post("/api/jobs", {"protocol": str(proto)})
    job = d.wait_job(job["id"], ("done", "faulted", "aborted"), timeout=600)
    cpu = _cpu_s(d.proc.pid) - cpu0
    if job["status"] != "done":
        raise RuntimeError(f"the benchmark's job {job['status']}: {job['reason']}")
    if poller is not None:
        poller.stop.set()
        poller.join()
    for x in dash:
        x.stop.set()
    wall = job["ended"] - job["started"]
    samples = _force_samples(job["run_file"])
    out: dict[str, Any] = {"dashboards": dashboards, "status": job["status"], "wall_s": wall,
                           "force_samples": samples, "force_samples_per_s": samples / wall,
                           "daemon_cpu_s": cpu, "force_samples_per_cpu_s": samples / cpu,
                           "events_per_dashboard": [x.events for x in dash]}
    if poller is not None and poller.latencies:
        lat = sorted(poller.latencies)
        out["status_requests"] = len(lat)
        out["p50_ms"] = 1e3 * statistics.median(lat)
        out["p99_ms"] = 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))]
        out["max_ms"] = 1e3 * lat[-1]
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rig.bench.daemon",
                                description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    from rig.daemon.testing import DaemonProcess

    with tempfile.TemporaryDirectory() as tmp:
        proto = Path(tmp) / "bench.yaml"
        proto.write_text(PROTOCOL)
        results: dict[str, Any] = {"throughput": [], "latency": []}
        with DaemonProcess(Path(tmp) / "state", "--on-failure", "continue") as d:
            _one_job(d, proto, 0, False)  # warm-up: numba, caches, first files
            for _ in range(args.repeats):
                for n in (0, 3):
                    r = _one_job(d, proto, n, False)
                    results["throughput"].append(r)
                    print(f"throughput  dashboards={n}  {r['wall_s']:.2f} s  "
                          f"{r['force_samples_per_s'] / 1e3:.0f} k force samples/s  "
                          f"{r['force_samples_per_cpu_s'] / 1e3:.0f} k per daemon CPU s  "
                          f"events/dashboard {r['events_per_dashboard']}", flush=True)
            for n in (0, 3):
                r = _one_job(d, proto, n, True)
                results["latency"].append(r)
                print(f"latency     dashboards={n}  {r['status_requests']} status requests "
                      f"while acquiring: p50 {r['p50_ms']:.2f} ms  p99 {r['p99_ms']:.2f} ms  "
                      f"max {r['max_ms']:.1f} ms  (job {r['wall_s']:.2f} s, "
                      f"{r['force_samples_per_s'] / 1e3:.0f} k samples/s)", flush=True)
    results["summary"] = {}
    for key, what in (("force_samples_per_s", "per wall s"),
                      ("force_samples_per_cpu_s", "per daemon CPU s")):
        by: dict[int, list[float]] = {0: [], 3: []}
        for r in results["throughput"]:
            by[r["dashboards"]].append(r[key])
        m0, m3 = statistics.median(by[0]), statistics.median(by[3])
        spread = (max(by[0]) - min(by[0])) / m0
        results["summary"][key] = {"median_0": m0, "median_3": m3,
                                   "change_with_3_dashboards": m3 / m0 - 1.0,
                                   "spread_0": spread}
        print(f"median {what}: {m0 / 1e3:.0f} k without, {m3 / 1e3:.0f} k with 3 "
              f"dashboards ({100 * (m3 / m0 - 1):+.1f} %; spread without: "
              f"{100 * spread:.1f} %)")
    results["load_average"] = os.getloadavg()
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
