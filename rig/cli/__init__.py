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
import tempfile
import time
from pathlib import Path

from rig import __version__
from rig.cli.helptext import epilog, verb
from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_FAULTED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
)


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
    parser = argparse.ArgumentParser(
        prog="rig", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="sonorig: control and acquisition of the sonofluidized granular "
                    "rheometer.\n\nrig VERB --help says what each verb does, its defaults, "
                    "an example and its exit codes.",
        epilog=epilog(["rig run demo --sim && rig report runs --out report",
                       "rig daemon --sim &  rig submit protocols/paper-wire.yaml; rig status"],
                      (EXIT_OK, EXIT_FAULTED, EXIT_INVALID, EXIT_ENVIRONMENT,
                       EXIT_INTERRUPTED)))
    parser.add_argument("--version", action="version", version=f"sonorig {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = verb(sub, "demo", "draw the simulated rig's physics core (the models' figures)",
                examples=["rig demo --out out"], exits=(EXIT_OK,))
    demo.add_argument("--out", type=Path, default=Path("out"), help="output directory")
    from rig.cli import daemon as daemon_cmd
    from rig.cli import plan as plan_cmd
    from rig.cli import report as report_cmd
    from rig.cli import run as run_cmd
    from rig.cli import validate as validate_cmd

    validate_cmd.add_parser(sub)
    plan_cmd.add_parser(sub)
    run_cmd.add_parsers(sub)
    report_cmd.add_parser(sub)
    daemon_cmd.add_parsers(sub)
    sim = verb(sub, "sim", "the simulated rig: 'rig sim serve --help', 'rig sim ensemble --help'",
               examples=["rig sim serve --ports-file ports.json",
                         "rig sim ensemble demo -n 8 --out ens"], exits=(EXIT_OK, EXIT_INVALID))
    sim_sub = sim.add_subparsers(dest="sim_command", required=True)
    sim_sub.add_parser("serve", add_help=False,
                       help="serve the simulated instruments on loopback (see --help)")
    from rig.cli import sim as sim_cmd

    sim_cmd.add_parsers(sim_sub)
    args, rest = parser.parse_known_args(argv)
    if rest and not (args.command == "sim" and args.sim_command == "serve"):
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    try:
        return _dispatch(args, rest)
    except KeyboardInterrupt:
        print(f"rig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # the last line of defence: a message, never a traceback
        return _report_failure(args.command, exc)


def _dispatch(args: argparse.Namespace, rest: list[str]) -> int:
    from rig.cli import daemon as daemon_cmd
    from rig.cli import report as report_cmd
    from rig.cli import run as run_cmd
    from rig.cli import validate as validate_cmd

    if args.command == "demo":
        return _demo(args.out)
    if args.command == "validate":
        return validate_cmd.run(args)
    if args.command == "run":
        return run_cmd.cmd_run(args)
    if args.command == "continue":
        return daemon_cmd.resume_daemon(args)
    if args.command == "resume":
        if args.run is None:
            print("rig resume: name the run file to resume (rig resume RUN.h5); the "
                  "daemon's paused queue goes on with 'rig continue'", file=sys.stderr)
            return EXIT_INVALID
        return run_cmd.cmd_resume(args)
    if args.command in daemon_cmd.COMMANDS:
        return daemon_cmd.run(args)
    if args.command == "report":
        return report_cmd.run(args)
    if args.command == "sim" and args.sim_command == "ensemble":
        from rig.cli import sim as sim_cmd

        return sim_cmd.run_ensemble(args)
    if args.command == "plan":
        from rig.cli import plan as plan_cmd

        return plan_cmd.run(args)
    # argparse admits only the subcommands above: what is left is `rig sim serve`.
    from simulators.simrig.serve import main as serve

    return serve(rest, prog="rig sim serve")


def _report_failure(command: str, exc: BaseException) -> int:
    """``rig <verb>: <what> <where> <what to do>`` on stderr; the documented exit code."""
    from rig.errors import exit_code_for, explain

    code = exit_code_for(exc)
    print(f"rig {command}: {explain(exc)}", file=sys.stderr)
    if code == EXIT_INTERNAL:
        import traceback

        log = Path(tempfile.gettempdir()) / f"sonorig-crash-{os.getpid()}.txt"
        try:
            log.write_text("".join(traceback.format_exception(exc)), encoding="utf-8")
            where = f"the details are in {log}"
        except OSError:
            where = "the details could not be written to a file"
        print(f"rig {command}: this is a bug in sonorig, not a problem of the rig or of "
              f"the input: please report it; {where}", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
