"""``rig validate PROTOCOL [--rig RIG.yaml | --sim]``: check a protocol, print its plan.

Exit 0 when valid, 2 when not (every problem printed, one a line, ``file:line key: message``).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from rig.cli.helptext import verb
from rig.errors import EXIT_INVALID, EXIT_OK, ConfigError

if TYPE_CHECKING:  # the protocol stack is imported by the verb that needs it, not by `rig`
    from rig.config import RigConfig
    from rig.vocabulary.plan import Plan


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = verb(subparsers, "validate", "check a protocol and print its expanded plan",
             details="Every problem is listed as file:line key: message; nothing is contacted.",
             examples=["rig validate demo --sim", "rig validate my-sweep.yaml --rig my-lab.yaml"],
             exits=(EXIT_OK, EXIT_INVALID))
    p.add_argument("protocol", type=Path, help="protocol YAML, e.g. protocols/demo.yaml")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--rig", type=Path, default=None,
                       help="rig config to check against instead of the protocol's own 'rig:'")
    which.add_argument("--sim", action="store_true",
                       help="check against the simulated rig's config, as 'rig run --sim' runs")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of shuffled sweeps (default: the protocol's, or one drawn)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rig.config import load_rig_config
    from rig.protocol.errors import ProtocolError
    from rig.protocol.library import resolve
    from rig.protocol.load import load_protocol

    args.protocol = resolve(args.protocol)
    rig, what = None, ""
    if getattr(args, "sim", False):
        from rig.protocol.rigload import sim_rig_config as _sim_rig

        rig, what = _rig_or_problems(_sim_rig, "the simulated rig's config")
    elif getattr(args, "rig", None) is not None:
        rig, what = _rig_or_problems(lambda: load_rig_config(args.rig),
                                     f"the rig config {args.rig}")
    if rig is None and what:
        return EXIT_INVALID
    try:
        plan = load_protocol(args.protocol, rig=rig, seed=getattr(args, "seed", None))
    except ProtocolError as exc:
        for problem in exc.problems:
            print(problem)
        print(f"invalid: {args.protocol} ({_count(exc.total)})")
        return EXIT_INVALID
    print(render_plan(plan))
    return EXIT_OK


def _rig_or_problems(load: Callable[[], RigConfig], what: str) -> tuple[RigConfig | None, str]:
    """(the rig config, "") or, after printing its problems, (None, what)."""
    try:
        return load(), ""
    except ConfigError as exc:
        problems = str(exc).splitlines()
        for problem in problems:
            print(problem)
        print(f"invalid: {what} ({_count(len(problems))})")
        return None, what


def _count(n: int) -> str:
    return f"{n} problem{'s' if n != 1 else ''}"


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
