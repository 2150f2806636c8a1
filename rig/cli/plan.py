"""``rig plan PROTOCOL (--sim | --from RUN.h5 ...) [--target "V*: 2 %"]``: what a protocol
buys before it runs.

Validates the protocol as ``rig validate`` does, builds the measurement model (the
simulated rig's physics, or earlier run files of the same rig), forecasts the 1-sigma
error of every quantity the report will fit (Monte Carlo through the report's own
fits), shows what repeats, pull distance, velocities and levels change, with their rig
time (table, plan.csv, plan.png), and with ``--target`` proposes the cheapest allowed
protocol that reaches every target, as YAML. Nothing is contacted, nothing moves.

Exit 0; 1 when a target cannot be reached by any allowed protocol (the best reachable
error is printed); 2 on bad input (a protocol that fails validation, a malformed target,
an unknown quantity, an unreadable run file), never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rig.cli.helptext import verb
from rig.errors import EXIT_FAULTED, EXIT_INVALID, EXIT_OK, ConfigError

#: what --target may change (rig.plan.search.ALLOWED; not imported: numpy at startup)
ALLOWED = ("repeats", "distance", "velocities", "per-level", "ends")


def add_parser(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = verb(sub, "plan", "forecast the errors a protocol buys, and the cheapest protocol "
             "for a target, before anything runs",
             details="The measurement model comes from the simulated rig's physics (--sim) "
                     "or from earlier run files of the same rig (--from). The forecast runs "
                     "synthetic campaigns through the report's own fits. --target changes "
                     "only repeats, pull distance and the velocities, per vibration "
                     "level, the ends of a level's velocities repeated more than its "
                     "interior (--allow); "
                     "never the preparation, the levels or what the model does not know "
                     "(packing history).\nExit 1: no allowed protocol reaches a target (the "
                     "best reachable error is printed).",
             examples=["rig plan protocols/paper-wire.yaml --sim --out plan",
                       "rig plan paper-wire --sim --target 'V*: 1.2 %' --target "
                       "'beta [0 %, all velocities]: 0.01'",
                       "rig plan my-sweep.yaml --from runs/week1.h5 runs/week2.h5"],
             exits=(EXIT_OK, EXIT_FAULTED, EXIT_INVALID))
    p.add_argument("protocol", type=Path, help="protocol YAML, or a library name (demo)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--sim", action="store_true",
                     help="the model from the simulated rig's physics (and the protocol "
                          "checked against the simulated rig's config)")
    src.add_argument("--from", dest="runs", nargs="+", type=Path, metavar="RUN.h5",
                     help="the model from earlier run files of the same rig")
    p.add_argument("--sim-config", type=Path, default=None, metavar="SIMRIG.yaml",
                   help="other simulated physics, as 'rig run --sim --sim-config'")
    p.add_argument("--rig", type=Path, default=None,
                   help="rig config to validate against instead of the protocol's 'rig:'")
    p.add_argument("--target", action="append", default=[], metavar="'NAME: ERROR'",
                   help="a wanted 1-sigma error, e.g. 'V*: 2 %%', 'beta: 0.01', "
                        "'V*: 0.01 mm/s'; may be repeated (default: none)")
    p.add_argument("--allow", default=",".join(ALLOWED),
                   help="what --target may change, comma separated, of "
                        f"{', '.join(ALLOWED)} (default: all)")
    p.add_argument("--max-repeats", type=int, default=12,
                   help="most repeats --target tries (default: 12)")
    p.add_argument("--keep-fits", action="store_true",
                   help="--target keeps every fit the protocol as written makes (default: "
                        "only the targets count; the fits given up are listed)")
    p.add_argument("--draws", type=int, default=200,
                   help="synthetic campaigns per forecast")
    p.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo")
    p.add_argument("--no-variations", action="store_true",
                   help="skip the variations table and figure (faster)")
    p.add_argument("--out", type=Path, default=Path("plan"),
                   help="output directory: plan.csv, plan.png, the proposal's YAML")
    p.add_argument("--proposal", type=Path, default=None, metavar="FILE.yaml",
                   help="where the proposed protocol goes (default: OUT/<name>-proposed.yaml)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except ConfigError as exc:  # PlanError too: bad targets, run files that cannot serve
        print(f"rig plan: {exc}", file=sys.stderr)
        return EXIT_INVALID


def _run(args: argparse.Namespace) -> int:
    from rig.config import load_rig_config
    from rig.plan.design import Variant, design
    from rig.plan.model import PlanError, runs_model, sim_model
    from rig.plan.output import (
        forecast_lines,
        model_lines,
        proposal_text,
        pull_lines,
        target_lines,
        variation_lines,
        write_csv,
        write_figure,
    )
    from rig.plan.search import search
    from rig.plan.target import parse_target
    from rig.plan.variations import evaluate, variations
    from rig.protocol.errors import ProtocolError
    from rig.protocol.library import resolve
    from rig.protocol.load import load_protocol
    from rig.vocabulary.rig_limits import RigLimits

    targets = [parse_target(t) for t in args.target]  # bad targets before any work
    allowed = [a.strip() for a in args.allow.split(",") if a.strip()]
    bad = [a for a in allowed if a not in ALLOWED]
    if bad:
        raise PlanError(f"--allow {args.allow!r}: {', '.join(bad)} cannot be changed by "
                        f"rig plan; allowed are {', '.join(ALLOWED)}")
    if args.draws < 2 or args.max_repeats < 1:
        raise PlanError("--draws must be at least 2 and --max-repeats at least 1")
    if args.sim_config is not None and not args.sim:
        raise PlanError("--sim-config goes with --sim")
    protocol = resolve(args.protocol)
    rig = None
    if args.rig is not None:
        rig = load_rig_config(args.rig)
    elif args.sim:
        from rig.protocol.rigload import sim_rig_config

        rig = sim_rig_config()
    try:
        plan = load_protocol(protocol, rig=rig)
    except ProtocolError as exc:
        for problem in exc.problems:
            print(problem, file=sys.stderr)
        print(f"rig plan: {protocol} is not a valid protocol ({exc.total} problem"
              f"{'s' if exc.total != 1 else ''}; rig validate {protocol} lists them)",
              file=sys.stderr)
        return EXIT_INVALID
    specs = design(plan)
    if not specs:
        raise PlanError(f"{protocol}: the protocol has no pull: nothing for the report to fit")
    limits = RigLimits.from_rig(rig)
    model = (sim_model(args.sim_config, max_drive_vpp=limits.max_drive_vpp,
                       force_rate_hz=limits.force_rate_hz)
             if args.sim else runs_model(args.runs))
    print(f"protocol   {plan.name}  ({plan.path})")
    print(f"design     {sum(s.repeats for s in specs)} pulls: {len(specs)} kinds "
          f"(intruder x level x velocity), rig time {plan.estimated_s / 3600:.1f} h "
          "(rig validate's estimate)")
    print("\n".join(model_lines(model)))
    print("\n".join(pull_lines(specs, model)))
    base = evaluate(plan, Variant(), model, rig, draws=args.draws, seed=args.seed,
                    family="protocol", setting="as written")
    assert base.forecast is not None
    print("\n".join(forecast_lines(base.forecast)))
    out: Path = args.out
    if not args.no_variations:
        rows = variations(plan, model, rig, draws=args.draws, seed=args.seed)
        print("\n".join(variation_lines(rows)))
        print(write_csv(out / "plan.csv", rows))
        print(write_figure(out / "plan.png", rows))
    if not targets:
        return EXIT_OK
    from rig.plan.target import check

    for c in check(targets, base.forecast):
        if not c.key:
            raise PlanError(f"--target {c.target.text!r}: the report fits no "
                            f"{c.target.parameter}"
                            + (f" matching [{c.target.qualifier}]" if c.target.qualifier
                               else "") + f" for {protocol}; its quantities are: "
                            + "; ".join(q.key for q in base.forecast.quantities))
    print("target search (never changed: the preparation, the tare, the levels, the sweeps' "
          "order keyword and seed, and what the model does not know, such as packing "
          "history)")
    s = search(plan, model, targets, rig, allowed=allowed, draws=args.draws,
               seed=args.seed, max_repeats=args.max_repeats, keep_fits=args.keep_fits,
               progress=lambda msg: print(f"rig plan: {msg}", file=sys.stderr))
    print("\n".join(target_lines(s)))
    if s.best is None:
        return EXIT_FAULTED
    dest = args.proposal or out / f"{plan.name}-proposed.yaml"
    text = proposal_text(plan, s, s.checks, model, dest, allowed, plan.estimated_s / 3600)
    dest.parent.mkdir(parents=True, exist_ok=True)
    dest.write_text(text, encoding="utf-8")
    print(dest)
    return EXIT_OK
