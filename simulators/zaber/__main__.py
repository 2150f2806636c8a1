"""Run a simulated Zaber stage on the wall clock, for trying the software by hand.

    python -m simulators.zaber [--port 55551] [--pty]
"""

from __future__ import annotations

import argparse
import threading

from simulators.clock import VirtualClock

from .axis import ZaberAxisSim
from .transport import ZaberPtyServer, ZaberTcpServer


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m simulators.zaber", description=__doc__)
    ap.add_argument("--port", type=int, default=55551, help="loopback TCP port (0: any)")
    ap.add_argument("--pty", action="store_true", help="serve on a pty instead of TCP")
    args = ap.parse_args(argv)
    axis = ZaberAxisSim(VirtualClock(realtime=True))
    server = ZaberPtyServer(axis) if args.pty else ZaberTcpServer(axis, port=args.port)
    with server:
        where = server.device_path if isinstance(server, ZaberPtyServer) else server.url
        print(f"simulated Zaber stage on {where} (Ctrl-C to stop)", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
