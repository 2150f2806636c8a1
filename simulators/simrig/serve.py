"""``serve [--config SIMRIG.yaml] [--ports-file FILE] [--realtime] [--seed N] [--generator MODEL]``.

Starts the simulated rig, prints its endpoints as one JSON line (and writes them to
the ports file, atomically, if asked), then serves until SIGINT or SIGTERM and stops
every server before exiting 0. Exit 2: bad arguments or config.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import stat
import sys
import threading
from pathlib import Path
from types import FrameType

import yaml

from simulators.simrig.config import SimConfigError, SimRigConfig
from simulators.simrig.models import DEFAULT_GENERATOR, simulated_generators
from simulators.simrig.rig import SimulatedRig

# Bounds on a config file, as the rig's own loader has them (simulators never import
# rig): a file this size or shape is no simulated rig, and would stall the parse.
MAX_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_NODES = 100_000  # values, aliases expanded
_Loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the safe constructors only


def load_config(path: str | None) -> SimRigConfig:
    """The sim config from a YAML file (None: the defaults); SimConfigError if malformed."""
    if path is None:
        return SimRigConfig()
    text = _read(path)
    _check_events(text, path)
    try:
        data = yaml.load(text, Loader=_Loader)  # a SafeLoader: plain data only
    except yaml.YAMLError as exc:
        raise _not_yaml(path, exc) from None
    return SimRigConfig.from_dict(data, path)


def _not_yaml(path: str, exc: yaml.YAMLError) -> SimConfigError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    line = f":{mark.line + 1}" if mark is not None else ""
    return SimConfigError(f"{path}{line}: not valid YAML: {getattr(exc, 'problem', None) or exc}")


def _read(path: str) -> str:
    """A regular file of at most MAX_BYTES of UTF-8 (never a device or a pipe)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise SimConfigError(f"{path}: cannot read the simulated rig config: not a "
                                 "regular file")
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise SimConfigError(f"{path}: cannot read the simulated rig config: {reason}") from None
    if len(raw) > MAX_BYTES:
        raise SimConfigError(f"{path}: larger than {MAX_BYTES} bytes: not a simulated rig "
                             "config")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise SimConfigError(f"{path}:{line}: not UTF-8 text") from None


def _check_events(text: str, path: str) -> None:
    """Refuse deep nesting and alias bombs from the event stream, before composing."""
    sizes: dict[str, int] = {}  # anchor -> its node count, aliases inside expanded
    stack = [0]  # node counts of the open collections (the first: the document)
    anchors: list[str | None] = [None]
    total = 0
    loader = _Loader(text)
    try:
        while loader.check_event():
            event = loader.get_event()
            line = event.start_mark.line + 1
            if isinstance(event, yaml.CollectionStartEvent):
                if len(stack) > MAX_DEPTH:
                    raise SimConfigError(f"{path}:{line}: nested more than {MAX_DEPTH} deep")
                stack.append(1)
                anchors.append(event.anchor)
                total += 1
            elif isinstance(event, yaml.CollectionEndEvent):
                count, anchor = stack.pop(), anchors.pop()
                if anchor is not None:
                    sizes[anchor] = count
                stack[-1] += count
            elif isinstance(event, yaml.ScalarEvent | yaml.AliasEvent):
                n = 1 if isinstance(event, yaml.ScalarEvent) else sizes.get(event.anchor, 1)
                if isinstance(event, yaml.ScalarEvent) and event.anchor is not None:
                    sizes[event.anchor] = 1
                stack[-1] += n
                total += n
            if total > MAX_NODES:
                raise SimConfigError(f"{path}:{line}: more than {MAX_NODES} keys and values once "
                                     "aliases are expanded: not a simulated rig config")
    except yaml.YAMLError as exc:
        raise _not_yaml(path, exc) from None
    finally:
        loader.dispose()


def write_ports(path: str, endpoints: dict[str, object]) -> None:
    """Write the endpoints JSON so a reader never sees a half-written file."""
    tmp = Path(f"{path}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(endpoints, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def main(argv: list[str] | None = None, prog: str = "serve") -> int:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[1])
    parser.add_argument("--config", help="simulated rig YAML (default: built-in values)")
    parser.add_argument("--ports-file", help="write the endpoints JSON here too")
    parser.add_argument("--realtime", action="store_true",
                        help="follow the wall clock instead of the DAQ-paced virtual clock")
    parser.add_argument("--seed", type=int, default=0, help="seed of all noise (default 0)")
    parser.add_argument("--generator", default=DEFAULT_GENERATOR, choices=simulated_generators(),
                        help="the generator model served, as the rig config's generator "
                             f"model: names it (default {DEFAULT_GENERATOR}; "
                             "protocols/rigs/sim-sdg.yaml wants siglent-sdg)")
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
    except SimConfigError as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rig = SimulatedRig(config, realtime=args.realtime, seed=args.seed,
                       generator=args.generator)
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
