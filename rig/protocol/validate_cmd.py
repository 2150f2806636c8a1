"""``rig validate PROTOCOL [--rig RIG.yaml]``: check a protocol, print its expanded plan.

Exit 0 when valid, 2 when not (every problem printed, one a line, ``file:line key: message``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.config import load_rig_config
from rig.errors import ConfigError
from rig.protocol.load import load_protocol
from rig.protocol.model import Plan, ProtocolError

EXIT_OK = 0
EXIT_INVALID = 2


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("validate", help="check a protocol and print its expanded plan",
                              description=__doc__.splitlines()[0])
    p.add_argument("protocol", type=Path, help="protocol YAML, e.g. protocols/demo.yaml")
    p.add_argument("--rig", type=Path, default=None,
                   help="rig config to check against instead of the protocol's own 'rig:'")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of shuffled sweeps (default: the protocol's, or one drawn)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    rig = None
    if getattr(args, "rig", None) is not None:
        try:
            rig = load_rig_config(args.rig)
        except ConfigError as exc:
            print(f"{exc}", file=sys.stdout)
            print(f"invalid: the rig config {args.rig} (1 problem)")
            return EXIT_INVALID
    try:
        plan = load_protocol(args.protocol, rig=rig, seed=getattr(args, "seed", None))
    except ProtocolError as exc:
        for problem in exc.problems:
            print(problem)
        n = len(exc.problems)
        print(f"invalid: {args.protocol} ({n} problem{'s' if n != 1 else ''})")
        return EXIT_INVALID
    print(render_plan(plan))
    return EXIT_OK


def render_plan(plan: Plan) -> str:
    lines = [f"protocol   {plan.name}  ({plan.path}, sha256 {plan.sha256[:12]})",
             f"rig        {plan.rig_path if plan.rig_path is not None else '(none)'}",
             f"attended   {'yes' if plan.attended else 'no'}",
             f"order      {plan.order}" + (f"  seed {plan.seed}" if plan.seed is not None
                                            else ""),
             f"units      {len(plan.units)}", ""]
    width = max((len(u.id) for u in plan.units), default=2)
    lines.append(f"{'#':>4}  {'id':<{width}}  {'estimated':>10}  label")
    for u in plan.units:
        lines.append(f"{u.index:>4}  {u.id:<{width}}  {_hms(u.estimated_s):>10}  {u.label}")
    lines += ["",
              f"estimated duration  {plan.estimated_s / 3600:.3f} h  ({_hms(plan.estimated_s)})",
              f"expected data       {plan.estimated_bytes / 1e6:.1f} MB (uncompressed)"]
    for w in plan.warnings:
        lines.append(f"warning: {w}")
    lines.append("valid")
    return "\n".join(lines)


def _hms(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
