"""Dispatch ``python -m simulators.bench {stickslip,packing,daq} [options]``."""

from __future__ import annotations

import importlib
import sys

#: Benchmark name -> module holding its ``main(argv) -> int``, imported only when asked
#: for so that one missing or broken benchmark does not stop the others.
BENCHMARKS = {
    "stickslip": "simulators.bench.stickslip",
    "packing": "simulators.bench.packing",
    "daq": "simulators.bench.daq",
}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] in ("-h", "--help") or args[0] not in BENCHMARKS:
        names = ", ".join(BENCHMARKS)
        print(f"usage: python -m simulators.bench {{{names}}} [options]", file=sys.stderr)
        return 0 if args and args[0] in ("-h", "--help") else 2
    name, rest = args[0], args[1:]
    try:
        module = importlib.import_module(BENCHMARKS[name])
    except ModuleNotFoundError as exc:
        if exc.name != BENCHMARKS[name]:
            raise
        print(f"benchmark {name!r} does not exist yet ({BENCHMARKS[name]} is missing)",
              file=sys.stderr)
        return 2
    return int(module.main(rest))


if __name__ == "__main__":
    sys.exit(main())
