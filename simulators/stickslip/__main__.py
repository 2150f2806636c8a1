"""Command line of the spring-block model.

    python -m simulators.stickslip figure4a --out DIR
    python -m simulators.stickslip figure4b --out DIR
    python -m simulators.stickslip mean-force V GAMMA OMEGA [--rtol R]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .api import ModelInputError, mean_force, threshold_estimate


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simulators.stickslip",
                                     description="The paper's spring-block model (section 4).")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, text in (("figure4a", "mean force vs velocity at w = 10 (CSV + PNG)"),
                       ("figure4b", "low-velocity threshold vs gamma (CSV + PNG)")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    p = sub.add_parser("mean-force", help="one steady-state mean force")
    p.add_argument("velocity", type=float)
    p.add_argument("gamma", type=float)
    p.add_argument("omega", type=float)
    p.add_argument("--rtol", type=float, default=1e-6)
    p = sub.add_parser("threshold", help="the V -> 0 limit of the mean force")
    p.add_argument("gamma", type=float)
    p.add_argument("omega", type=float)
    args = parser.parse_args(argv)
    try:
        if args.command in ("figure4a", "figure4b"):
            from . import figures

            t0 = time.perf_counter()
            paths = getattr(figures, args.command)(args.out)
            for path in paths:
                print(path)
            print(f"{args.command}: {time.perf_counter() - t0:.2f} s", file=sys.stderr)
        elif args.command == "mean-force":
            r = mean_force(args.velocity, args.gamma, args.omega, rtol=args.rtol)
            print(f"<F> = {r.value:.12g} +- {r.error:.2g}  regime={r.regime.value} "
                  f"method={r.method} cycle={r.cycle_periods:g} periods "
                  f"integrated={r.periods:.6g} periods")
        else:
            t = threshold_estimate(args.gamma, args.omega)
            print(f"threshold = {t.value:.12g} +- {t.error:.2g} (approach ~ V^{t.exponent:.3g})")
    except ModelInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
