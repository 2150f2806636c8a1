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
from rig.errors import EXIT_INTERNAL, EXIT_INTERRUPTED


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
    from rig.cli import daemon as daemon_cmd
    from rig.cli import report as report_cmd
    from rig.cli import run as run_cmd
    from rig.cli import validate as validate_cmd

    validate_cmd.add_parser(sub)
    run_cmd.add_parsers(sub)
    report_cmd.add_parser(sub)
    daemon_cmd.add_parsers(sub)
    sim = sub.add_parser("sim", help="the simulated rig")
    sim_sub = sim.add_subparsers(dest="sim_command", required=True)
    sim_sub.add_parser("serve", add_help=False,
                       help="serve the simulated instruments on loopback (see --help)")
    args, rest = parser.parse_known_args(argv)
    if args.command != "sim" and rest:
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
    if args.command == "resume":
        if args.run is None:  # a bare `rig resume`: the daemon's paused queue
            return daemon_cmd.resume_daemon(args)
        return run_cmd.cmd_resume(args)
    if args.command in daemon_cmd.COMMANDS:
        return daemon_cmd.run(args)
    if args.command == "report":
        return report_cmd.run(args)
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
