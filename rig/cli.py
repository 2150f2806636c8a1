"""The operator's command line: ``rig``.

``rig validate``, ``rig run``, ``rig resume`` and ``rig report`` work on run files and
protocols; ``rig daemon`` and its client (``submit``, ``status``, ``queue`` ...) run
protocols one after another in a long-running service; ``rig sim serve`` runs the
simulated instruments on loopback; ``rig demo`` the physics core's figures.
"""

from __future__ import annotations

import os

# One BLAS thread: the rig's arrays are small per call, and BLAS worker threads spin on
# the two cores the DAQ server and the engine share (set before numpy is imported).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import sys
import time
from pathlib import Path

from rig import __version__


def _demo(out: Path) -> int:
    # Imported here: the simulators are only needed by the commands that run them.
    from simulators.packing.plots import write_figures
    from simulators.stickslip import figures

    t0 = time.perf_counter()
    paths = [*figures.figure4a(out), *figures.figure4b(out), *write_figures(out)]
    for path in paths:
        print(path)
    print(f"demo: {len(paths)} files in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rig", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"sonorig {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run the simulated rig's physics core, write figures")
    demo.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    from rig import runcmd
    from rig.daemon import client_cmd
    from rig.protocol import validate_cmd
    from rig.report import cmd as report_cmd

    validate_cmd.add_parser(sub)
    runcmd.add_parsers(sub)
    report_cmd.add_parser(sub)
    client_cmd.add_parsers(sub)
    sim = sub.add_parser("sim", help="the simulated rig")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True)
    sim_sub.add_parser("serve", add_help=False,
                       help="serve the simulated instruments on loopback (see --help)")
    args, rest = parser.parse_known_args(argv)
    if args.command != "sim" and rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.command == "demo":
        return _demo(args.out)
    if args.command == "validate":
        return validate_cmd.run(args)
    if args.command == "run":
        return runcmd.cmd_run(args)
    if args.command == "resume":
        if args.run is None:  # a bare `rig resume`: the daemon's paused queue
            return client_cmd.resume_daemon(args)
        return runcmd.cmd_resume(args)
    if args.command in client_cmd.COMMANDS:
        return client_cmd.run(args)
    if args.command == "report":
        return report_cmd.run(args)
    # argparse admits only the subcommands above: what is left is `rig sim serve`.
    from simulators.simrig.serve import main as serve

    return serve(rest)


if __name__ == "__main__":
    sys.exit(main())
