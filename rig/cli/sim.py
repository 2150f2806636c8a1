"""``rig sim ensemble PROTOCOL -n N``: N seeded simulated campaigns per physics variant,
in parallel on dask.distributed, and the distribution of every fitted quantity against
the simulator's truth (`rig.ensemble`; docs/ensemble.md).

Exits 0 when every campaign ran (a campaign that fails is recorded with its message and
the ensemble goes on: the exit is then 1); 2 on bad input (protocol, sim config,
``--vary``), before anything runs; 3 when the scheduler given does not answer or the
output cannot be written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rig.cli.helptext import verb
from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_FAULTED,
    EXIT_INVALID,
    EXIT_OK,
    ConfigError,
    RigError,
)


def add_parsers(sim_sub: Any) -> None:
    p = verb(sim_sub, "ensemble", "run N seeded simulated campaigns of a protocol per "
             "physics variant on dask and compare every fitted quantity with the "
             "simulator's truth",
             details="Each campaign runs as 'rig run PROTOCOL --sim' + 'rig report' would\n"
                     "(the same drivers, engine and fits), with the simulated rig's seed\n"
                     "SEED0 + i and the order seed 1000000 + SEED0 + i; OUT/commands.txt\n"
                     "gives the 'rig run' that re-runs each by hand. Results go to\n"
                     "OUT/results/<variant>-<i>.json; a campaign already there is not run\n"
                     "again (run the same command to resume). The summary (bias, scatter,\n"
                     "coverage of the stated errors, pulls) is OUT/ensemble.csv and\n"
                     "OUT/ensemble.png; OUT/ensemble.json says what ran, on how many\n"
                     "workers, in how long. Exit 1: some campaign failed (its result\n"
                     "says why; the others ran). See docs/ensemble.md.",
             examples=["rig sim ensemble demo -n 8 --out ens",
                       "rig sim ensemble demo -n 20 --vary "
                       "packing.params.linear_velocity=6e-4,8.5e-4 --out ens-vstar",
                       "rig sim ensemble protocols/demo.yaml -n 4 --sim-config my-sim.yaml "
                       "--scheduler tcp://127.0.0.1:8786"],
             exits=(EXIT_OK, EXIT_FAULTED, EXIT_INVALID, EXIT_ENVIRONMENT))
    p.add_argument("protocol", type=Path,
                   help="protocol YAML, or the name of one in the library (e.g. demo)")
    p.add_argument("-n", type=int, required=True, dest="n",
                   help="campaigns per physics variant")
    p.add_argument("--sim-config", type=Path, action="append", default=[],
                   metavar="FILE", help="a simulated rig's YAML (physics and sensors); "
                   "repeatable: one variant each (default: the built-in simulated rig)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2,...",
                   help="set a key of the simulated rig's config to each value, e.g. "
                        "packing.params.linear_velocity=6e-4,8.5e-4; repeatable: the grid "
                        "of all (default: nothing varied)")
    p.add_argument("--seed0", type=int, default=0,
                   help="campaign i has sim seed SEED0 + i and order seed 1000000 + SEED0 + i")
    p.add_argument("--out", type=Path, default=Path("ensemble"), help="output directory")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running dask scheduler (tcp://HOST:PORT) whose workers see the "
                        "same files (default: a local cluster of --workers processes)")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--retries", type=int, default=2,
                   help="times a campaign whose worker was lost is given to a worker again")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the campaigns whose result says failed")
    p.add_argument("--refit", action="store_true",
                   help="run no campaign: fit the points stored in OUT again with the "
                        "report's current fits (after a change of the fit rules; the "
                        "points' windows and means stay as stored)")
    p.add_argument("--keep-runs", action="store_true",
                   help="keep each campaign's run file under OUT/work/ (default: removed)")


def run_ensemble(args: argparse.Namespace) -> int:
    from rig.ensemble.runner import run_ensemble as run
    from rig.ensemble.spec import Ensemble, check_n, parse_vary, variants
    from rig.protocol import load_protocol
    from rig.protocol.library import resolve
    from rig.protocol.rigload import sim_rig_config
    from rig.simulated import load_sim_config

    out: Path = args.out
    try:
        check_n(args.n)
        if args.workers is not None and args.workers < 1:
            raise_config(f"--workers {args.workers}: at least 1")
        if args.retries < 0:
            raise_config(f"--retries {args.retries}: 0 or more")
        protocol = resolve(args.protocol)
        load_protocol(protocol, seed=0, rig=sim_rig_config())  # its problems, first
        for f in args.sim_config:
            load_sim_config(f)
        vs = variants(list(args.sim_config), parse_vary(list(args.vary)), out / "variants")
        for v in vs:
            load_sim_config(v.path)  # a --vary value the simulated rig refuses
        ens = Ensemble(Path(protocol), vs, args.n, args.seed0)
    except RigError as exc:
        print(f"rig sim ensemble: {exc}", file=sys.stderr)
        return EXIT_INVALID
    print(f"ensemble: {args.n} campaign(s) x {len(vs)} variant(s) of {protocol}: "
          + ", ".join(v.name for v in vs), flush=True)
    try:
        result = run(ens, out, scheduler=args.scheduler, workers=args.workers,
                     retries=args.retries, retry_failed=args.retry_failed,
                     keep_runs=args.keep_runs, refit=args.refit,
                     say=lambda s: print(s, flush=True))
    except ConfigError as exc:  # OUT holds other campaigns under the same keys
        print(f"rig sim ensemble: {exc}", file=sys.stderr)
        return EXIT_INVALID
    for path in result.files:
        print(path)
    rate = result.per_core_hour
    print(f"ensemble: ran {result.ran} campaign(s) ({result.skipped} already done) in "
          f"{result.wall_s:.1f} s wall"
          + (f" on {result.workers} worker(s): {rate:.0f} campaigns per core-hour"
             if rate == rate else ""), file=sys.stderr)
    if result.failed:
        print(f"rig sim ensemble: {len(result.failed)} campaign(s) failed, recorded in "
              f"{out / 'results'}: {', '.join(result.failed[:5])}"
              + (" ..." if len(result.failed) > 5 else ""), file=sys.stderr)
        return EXIT_FAULTED
    return EXIT_OK


def raise_config(message: str) -> None:
    from rig.errors import ConfigError

    raise ConfigError(message)
