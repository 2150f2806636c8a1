"""What a notifier costs the engine's thread: ``python -m rig.bench notify [--events N]``.

One `rig.notify.Notifier` with one URL, a local HTTP endpoint on loopback (started
here) and then a closed port: the wall time of each listener call for an event that
sends nothing (``unit_end``) and for one that is sent (``operator``: the first ones
queued, the rest held by the rate limit), as the engine would call it; then what the
channels counted. The engine never waits on a send: these are the whole cost.
"""

from __future__ import annotations

import argparse
import logging
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class _Ok(BaseHTTPRequestHandler):
    def do_POST(self) -> None:
        self.rfile.read(int(self.headers.get("Content-Length", 0)))
        self.send_response(200)
        self.send_header("Content-Length", "0")
        self.end_headers()

    def log_message(self, *args: Any) -> None:
        pass


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main(argv: list[str] | None = None) -> int:
    from rig.notify import Notifier, NotifyConfig

    p = argparse.ArgumentParser(prog="python -m rig.bench notify", description=__doc__)
    p.add_argument("--events", type=int, default=2000, help="listener calls per kind")
    args = p.parse_args(argv)
    logging.getLogger("rig.notify").setLevel(logging.ERROR)  # the dead port's warnings
    logging.getLogger("apprise").setLevel(logging.CRITICAL)
    server = ThreadingHTTPServer(("127.0.0.1", 0), _Ok)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    targets = (("live endpoint", f"json://127.0.0.1:{server.server_address[1]}/bench"),
               ("closed port", f"json://127.0.0.1:{_closed_port()}/bench"))
    for label, url in targets:
        n = Notifier(NotifyConfig((url,), timeout_s=1.0), where="bench")
        n.start_run("bench", "bench.h5")
        for kind in ("unit_end", "operator"):
            times = []
            for i in range(args.events):
                t = time.perf_counter()
                n(kind, f"asked the operator: step {i}", {"unit_id": f"u{i}", "t_s": 1.0})
                times.append(time.perf_counter() - t)
            times.sort()
            k = len(times)
            print(f"{label:13s} {kind:9s} p50 {times[k // 2] * 1e6:6.1f} us  p99 "
                  f"{times[int(k * 0.99)] * 1e6:6.1f} us  max {times[-1] * 1e6:6.0f} us")
        t = time.perf_counter()
        n.close()
        print(f"{label:13s} close {time.perf_counter() - t:.2f} s; {n.counts}")
    server.shutdown()
    server.server_close()
    return 0
