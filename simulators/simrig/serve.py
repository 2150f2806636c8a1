"""``serve [--config SIMRIG.yaml] [--ports-file FILE] [--realtime] [--seed N]``.

Starts the simulated rig, prints its endpoints as one JSON line (and writes them to
the ports file, atomically, if asked), then serves until SIGINT or SIGTERM and stops
every server before exiting 0. Exit 2: bad arguments or config.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

import yaml

from simulators.simrig.config import SimConfigError, SimRigConfig
from simulators.simrig.rig import SimulatedRig


def load_config(path: str | None) -> SimRigConfig:
    """The sim config from a YAML file (None: the defaults); SimConfigError if malformed."""
    if path is None:
        return SimRigConfig()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise SimConfigError(f"{path}: cannot read the simulated rig config: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SimConfigError(f"{path}: not valid YAML: {exc}") from None
    return SimRigConfig.from_dict(data, path)


def write_ports(path: str, endpoints: dict[str, object]) -> None:
    """Write the endpoints JSON so a reader never sees a half-written file."""
    tmp = Path(f"{path}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(endpoints, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="serve", description=__doc__.split("\n\n")[1])
    parser.add_argument("--config", help="simulated rig YAML (default: built-in values)")
    parser.add_argument("--ports-file", help="write the endpoints JSON here too")
    parser.add_argument("--realtime", action="store_true",
                        help="follow the wall clock instead of the DAQ-paced virtual clock")
    parser.add_argument("--seed", type=int, default=0, help="seed of all noise (default 0)")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
    except SimConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rig = SimulatedRig(config, realtime=args.realtime, seed=args.seed)
    try:
        rig.start()
        endpoints = rig.endpoints()
        print(json.dumps(endpoints), flush=True)
        if args.ports_file:
            write_ports(args.ports_file, endpoints)
        stop.wait()
    finally:
        rig.stop()
        if args.ports_file:
            Path(args.ports_file).unlink(missing_ok=True)
        for s, handler in previous.items():
            signal.signal(s, handler)
    return 0


if __name__ == "__main__":
    sys.exit(main())
