"""The daemon under load: status latency while acquiring, and acquisition throughput
with and without dashboards; and the daemon against misbehaving clients.

``python -m rig.bench.daemon [--repeats N] [--cases A,B,...] [--out FILE.json]``

A daemon on the simulated rig (a child process, as in use) runs a raw-recording sweep
(force and lid raw, accelerometer snapshots) at the simulated DAQ's full speed: the
simulated clock moves as fast as the engine reads, so acquisition is CPU-bound and any
load the daemon adds shows as a drop in rig seconds per wall second.

- throughput: stored force samples per wall second of the job and per CPU second of the
  daemon process (the figure that other load on a shared machine does not move), with no
  dashboard and with three SSE clients reading /api/stream; runs alternate, N each;
- latency: GET /api/status from a client polling back to back (on its own thread)
  while a job acquires, with three dashboards connected; p50, p99, max.
- misbehaving: the same latency while, beside the poller, 100 clients hold idle
  connections, 10 send a POST body a byte every 50 ms and 10 announce a terabyte body,
  each starting again as soon as the daemon cuts it off;
- submits: 50 clients submit at once (the queue held): how many are answered 201;
- runaway: a protocol whose parse spins (``9**9**9 um/s``: main's parser evaluated it)
  submitted while a job acquires: when it is refused, status latency meanwhile, and the
  rig time the job made meanwhile.

Goal: p99 < 20 ms, also with misbehaving clients; no measurable throughput drop with
three dashboards; every one of 50 simultaneous submits answered.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import select
import socket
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


RUNAWAY = """\
protocol: runaway
steps:
  - sweep:
      over: {velocity: [9**9**9 um/s]}
      each:
        - pull: {intruder: wire, distance: 2 mm, return: true, vibration: 50 %}
"""

#: long enough (about 20 s) to be acquiring through a validation's whole time limit
LONG_PROTOCOL = PROTOCOL.replace("      each:", "      repeats: 6\n      each:")

CASES = ("throughput", "latency", "misbehaving", "submits", "runaway")


class Misbehaving(threading.Thread):
    """One client doing one wrong thing over and over until stopped: ``idle`` (connects,
    says nothing), ``slow`` (a POST whose 1000-byte body comes a byte every 50 ms),
    ``huge`` (a POST announcing a terabyte, ten times a second). ``answers`` counts the
    daemon's replies by status ("closed": it hung up without one)."""

    def __init__(self, host: str, port: int, kind: str, token: str) -> None:
        super().__init__(daemon=True)
        self.address, self.kind = (host, port), kind
        length = {"slow": 1000, "huge": 10 ** 12}.get(kind, 0)
        self.head = (f"POST /api/jobs HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: "
                     f"Bearer {token}\r\nContent-Length: {length}\r\n\r\n").encode()
        self.answers: dict[str, int] = {}
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                with socket.create_connection(self.address, timeout=60) as s:
                    what = self._once(s)
            except OSError as exc:
                what = type(exc).__name__
            self.answers[what] = self.answers.get(what, 0) + 1
            if self.kind == "huge":
                self.stop.wait(0.1)  # misbehaving, not a flood

    def _once(self, s: socket.socket) -> str:
        if self.kind != "idle":
            s.sendall(self.head)
        if self.kind == "slow":
            while not self.stop.is_set():
                if select.select([s], [], [], 0.05)[0]:
                    break  # the daemon answered (408)
                s.sendall(b" ")
        while not self.stop.is_set():
            if select.select([s], [], [], 0.2)[0]:
                got = s.recv(65536)
                return got.split(b" ", 2)[1].decode() if got.startswith(b"HTTP/") else "closed"
        return "stopped"


def _token(d: Any) -> str:
    return (d.state_dir / "token").read_text().strip()


def _latencies(lat: list[float]) -> dict[str, float]:
    lat = sorted(lat)
    return {"status_requests": len(lat), "p50_ms": 1e3 * statistics.median(lat),
            "p99_ms": 1e3 * lat[min(len(lat) - 1, int(0.99 * len(lat)))],
            "max_ms": 1e3 * lat[-1]}


def _misbehaving(d: Any, proto: Path, seconds: float = 30.0) -> dict[str, Any]:
    """Jobs back to back for ``seconds`` (several of the daemon's request time-outs, so
    that idle and slow clients are cut off and come back) with the misbehaving clients
    and the status poller running."""
    host, port = "127.0.0.1", d.info["port"]
    clients = [Misbehaving(host, port, kind, _token(d))
               for kind, n in (("idle", 100), ("slow", 10), ("huge", 10)) for _ in range(n)]
    for c in clients:
        c.start()
    time.sleep(0.5)
    poller = Poller(host, port)
    poller.start()
    t0, jobs = time.monotonic(), 0
    while time.monotonic() - t0 < seconds:
        job = d.client.post("/api/jobs", {"protocol": str(proto)})
        if d.wait_job(job["id"], ("done", "faulted", "aborted"), timeout=600)["status"] != "done":
            raise RuntimeError(f"the benchmark's job {job['id']} did not end done")
        jobs += 1
    poller.stop.set()
    poller.join()
    for c in clients:
        c.stop.set()
    answers: dict[str, dict[str, int]] = {}
    for c in clients:
        mine = answers.setdefault(c.kind, {})
        for what, n in c.answers.items():
            mine[what] = mine.get(what, 0) + n
    return {"jobs": jobs, "wall_s": time.monotonic() - t0, "misbehaving_answers": answers,
            **_latencies(poller.latencies)}


def _submits(d: Any, proto: Path, n: int = 50) -> dict[str, Any]:
    d.client.post("/api/pause")
    go = threading.Barrier(n)
    answers: list[Any] = []
    port, token = d.info["port"], _token(d)

    def submit() -> None:
        go.wait()
        t0 = time.perf_counter()
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
            conn.request("POST", "/api/jobs", json.dumps({"protocol": str(proto)}),
                         {"Authorization": f"Bearer {token}"})
            resp = conn.getresponse()
            data = json.loads(resp.read())
            conn.close()
            answers.append((resp.status, time.perf_counter() - t0, data.get("id")))
        except OSError as exc:
            answers.append((type(exc).__name__, time.perf_counter() - t0, None))

    threads = [threading.Thread(target=submit) for _ in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for _, _, jid in answers:
        if jid is not None:
            d.client.post(f"/api/jobs/{jid}/cancel")
    d.client.post("/api/resume")
    counts: dict[str, int] = {}
    for status, _, _ in answers:
        counts[str(status)] = counts.get(str(status), 0) + 1
    return {"clients": n, "answers": counts, "slowest_s": max(a[1] for a in answers)}


def _runaway(d: Any, proto: Path, bomb: Path) -> dict[str, Any]:
    poller = Poller("127.0.0.1", d.info["port"])
    job = d.client.post("/api/jobs", {"protocol": str(proto)})
    d.wait(lambda s: s["progress"] and s["progress"]["units_done"] >= 1, timeout=120)
    poller.start()
    time.sleep(0.5)
    rig0, n0 = d.status()["progress"]["rig_time_s"], len(poller.latencies)
    t0 = time.perf_counter()
    from rig.daemon.client import ApiRefused

    try:
        d.client.post("/api/jobs", {"protocol": str(bomb)})
        answer: Any = "queued (!)"
    except ApiRefused as exc:
        answer = {"status": exc.status, "problems": exc.data.get("problems")}
    refused_s = time.perf_counter() - t0
    rig1 = d.status()["progress"]["rig_time_s"]
    during = poller.latencies[n0:]
    poller.stop.set()
    poller.join()
    d.client.post("/api/abort", {"reason": "benchmark over"})
    d.wait_job(job["id"], ("aborted", "done", "faulted"))
    d.client.post("/api/resume")
    return {"answer": answer, "refused_after_s": refused_s,
            "rig_time_during_s": rig1 - rig0, **_latencies(during)}


def _force_samples(run_file: str) -> int:
    from rig.storage import open_run
    from rig.storage.schema import PULL_FORCE

    n = 0
    with open_run(run_file) as f:
        def visit(name: str, obj: Any) -> None:
            nonlocal n
            if name.endswith(PULL_FORCE) and hasattr(obj, "shape"):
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
        out.update(_latencies(poller.latencies))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rig.bench.daemon",
                                description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--cases", default=",".join(CASES),
                   help=f"comma-separated, of {', '.join(CASES)} (default: all)")
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    unknown = set(cases) - set(CASES)
    if unknown:
        p.error(f"unknown case(s): {', '.join(sorted(unknown))}")
    from rig.daemon.testing import DaemonProcess

    results: dict[str, Any] = {"throughput": [], "latency": []}
    with tempfile.TemporaryDirectory() as tmp:
        proto = Path(tmp) / "bench.yaml"
        proto.write_text(PROTOCOL)
        bomb = Path(tmp) / "runaway.yaml"
        bomb.write_text(RUNAWAY)
        long_proto = Path(tmp) / "long.yaml"
        long_proto.write_text(LONG_PROTOCOL)
        with DaemonProcess(Path(tmp) / "state", "--on-failure", "continue") as d:
            _one_job(d, proto, 0, False)  # warm-up: numba, caches, first files
            for _ in range(args.repeats if "throughput" in cases else 0):
                for n in (0, 3):
                    r = _one_job(d, proto, n, False)
                    results["throughput"].append(r)
                    print(f"throughput  dashboards={n}  {r['wall_s']:.2f} s  "
                          f"{r['force_samples_per_s'] / 1e3:.0f} k force samples/s  "
                          f"{r['force_samples_per_cpu_s'] / 1e3:.0f} k per daemon CPU s  "
                          f"events/dashboard {r['events_per_dashboard']}", flush=True)
            for n in (0, 3) if "latency" in cases else ():
                r = _one_job(d, proto, n, True)
                results["latency"].append(r)
                print(f"latency     dashboards={n}  {r['status_requests']} status requests "
                      f"while acquiring: p50 {r['p50_ms']:.2f} ms  p99 {r['p99_ms']:.2f} ms  "
                      f"max {r['max_ms']:.1f} ms  (job {r['wall_s']:.2f} s, "
                      f"{r['force_samples_per_s'] / 1e3:.0f} k samples/s)", flush=True)
            if "misbehaving" in cases:
                r = results["misbehaving"] = _misbehaving(d, proto)
                print(f"misbehaving {r['status_requests']} status requests while acquiring "
                      f"among 120 misbehaving clients: p50 {r['p50_ms']:.2f} ms  p99 "
                      f"{r['p99_ms']:.2f} ms  max {r['max_ms']:.1f} ms  ({r['jobs']} jobs in "
                      f"{r['wall_s']:.0f} s); their answers {r['misbehaving_answers']}",
                      flush=True)
            if "submits" in cases:
                r = results["submits"] = _submits(d, proto)
                print(f"submits     {r['clients']} at once: answers {r['answers']}, the "
                      f"slowest after {r['slowest_s']:.2f} s", flush=True)
            if "runaway" in cases:
                r = results["runaway"] = _runaway(d, long_proto, bomb)
                print(f"runaway     answered {r['answer']} after {r['refused_after_s']:.2f} s; "
                      f"meanwhile {r['status_requests']} status requests p50 "
                      f"{r['p50_ms']:.2f} ms  p99 {r['p99_ms']:.2f} ms  max "
                      f"{r['max_ms']:.1f} ms, the job made {r['rig_time_during_s']:.0f} s "
                      "of rig time", flush=True)
    results["summary"] = {}
    for key, what in (("force_samples_per_s", "per wall s"),
                      ("force_samples_per_cpu_s", "per daemon CPU s")):
        by: dict[int, list[float]] = {0: [], 3: []}
        for r in results["throughput"]:
            by[r["dashboards"]].append(r[key])
        if not by[0] or not by[3]:
            continue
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
        args.out.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
