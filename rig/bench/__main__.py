"""Dispatch ``python -m rig.bench NAME [options]`` (NAME: one of `BENCHMARKS`)."""

from __future__ import annotations

import importlib
import sys

#: Benchmark name -> module holding its ``main(argv) -> int``, imported only when asked.
BENCHMARKS = {
    "acquisition": "rig.bench.acquisition",
    "campaign": "rig.bench.campaign",
    "daemon": "rig.bench.daemon",
    "soak": "rig.bench.soak",
    "pull": "rig.bench.pull",
    "notify": "rig.bench.notify",
    "coverage": "rig.bench.coverage",
    "plan": "rig.bench.plan",
}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] in ("-h", "--help") or args[0] not in BENCHMARKS:
        names = ", ".join(BENCHMARKS)
        print(f"usage: python -m rig.bench {{{names}}} [options]", file=sys.stderr)
        return 0 if args and args[0] in ("-h", "--help") else 2
    module = importlib.import_module(BENCHMARKS[args[0]])
    return int(module.main(args[1:]))


if __name__ == "__main__":
    sys.exit(main())
