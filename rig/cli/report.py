"""``rig report RUN... [--out DIR]``: run files -> CSV tables, figures and one HTML page.

Works on finished, interrupted and still-running runs: what is there is reported, the
planned units that gave nothing are listed as gaps. A damaged run file (cut short,
overwritten) is reported as far as it can be read, with the damage named. Exits 0; 2
with one ``rig: <what> <where> <what to do>`` line per problem when an input is missing
or cannot be read as a run file; 3 when the report cannot be written (disk full,
permission); never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path
from typing import Any

from rig.cli.helptext import verb
from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_INTERNAL,
    EXIT_INVALID,
    EXIT_OK,
    RigError,
)


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``report`` subcommand on an argparse subparsers object."""
    p = verb(sub, "report", "analyse run files: CSV tables, the paper's figures and one "
             "HTML page",
             examples=["rig report runs --out report        # every run file under runs/",
                       "rig report runs/demo-*.h5 --out report-demo"],
             exits=(EXIT_OK, EXIT_INVALID, EXIT_ENVIRONMENT))
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="run files (.h5), or directories holding them")
    p.add_argument("--out", type=Path, default=Path("report"), help="output directory")
    p.add_argument("--grain-mass", type=float, default=None, metavar="KG",
                   help="mass of grains in the cell, for the packing fraction (with "
                        "--cell-length and --cell-width)")
    p.add_argument("--cell-length", type=float, default=None, metavar="M")
    p.add_argument("--cell-width", type=float, default=None, metavar="M")
    p.add_argument("--lid-offset", type=float, default=0.0, metavar="M",
                   help="lid reading of the empty cell's floor (default 0)")
    p.add_argument("--wire-scale", type=float, default=None, metavar="M",
                   help="overshoot length of the wire's steady-window rule (default 1 mm: a "
                        "third of the paper's 'a few mm')")
    p.add_argument("--bead-scale", type=float, default=None, metavar="M",
                   help="overshoot length for beads (default d / 3, d the grain diameter)")
    return p


def _expand(paths: list[Path]) -> tuple[list[Path], list[str]]:
    files: list[Path] = []
    problems: list[str] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob("*.h5"))
            if not found:
                problems.append(f"{p}: a directory with no run file (*.h5); give run "
                                "files or the directory that holds them")
            files.extend(found)
        elif p.exists():
            files.append(p)
        else:
            problems.append(f"{p}: no such file; give the path of a run file (.h5) or "
                            "of a directory of them")
    return files, problems


def run(args: argparse.Namespace) -> int:
    """Make the report; 0, or 2 / 3 / 70 with one message on stderr (see the module)."""
    try:
        return _run(args)
    except RigError as exc:  # a run file damaged where the analysis reads it
        print(f"rig: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except Exception as exc:  # a bug: say where, without a traceback
        frame = traceback.extract_tb(exc.__traceback__)[-1]
        print(f"rig: internal error in rig report ({type(exc).__name__}: {exc}) at "
              f"{frame.filename}:{frame.lineno}; please report it with the run file",
              file=sys.stderr)
        return EXIT_INTERNAL


def _run(args: argparse.Namespace) -> int:
    from rig.report.columns import fit_value
    from rig.report.figures import write_figures
    from rig.report.fitting import fits
    from rig.report.page import write_page
    from rig.report.runs import Geometry, Options, ReportError, load_campaign
    from rig.report.tables import points, write_tables

    files, problems = _expand(list(args.runs))
    geo_args = (args.grain_mass, args.cell_length, args.cell_width)
    if any(a is not None for a in geo_args) and not all(a is not None for a in geo_args):
        problems.append("--grain-mass, --cell-length and --cell-width go together")
    if problems:
        for msg in problems:
            print(f"rig: {msg}", file=sys.stderr)
        return EXIT_INVALID
    geometry = (Geometry(args.grain_mass, args.cell_length, args.cell_width, args.lid_offset)
                if args.grain_mass is not None else None)
    options = Options(geometry, args.wire_scale, args.bead_scale)
    try:
        campaign = load_campaign(files, options)
    except (ReportError, RigError) as exc:  # missing, not a run file, damaged beyond use
        print(f"rig: {exc}", file=sys.stderr)
        return EXIT_INVALID
    out: Path = args.out
    pts = points(campaign)
    fit_rows = fits(pts)
    try:
        written = write_tables(out, campaign, pts, fit_rows)
        figs = write_figures(out, campaign, pts, fit_rows)
        page = write_page(out / "report.html", campaign, pts, fit_rows, figs)
    except OSError as exc:  # the output directory: permission, read-only, disk full
        where = getattr(exc, "filename", None) or out
        print(f"rig: cannot write the report in {where}: {exc.strerror or exc}; choose "
              "another --out or free space", file=sys.stderr)
        return EXIT_ENVIRONMENT
    for path in [*written, *figs.values(), page]:
        print(path)
    for r in campaign.runs:
        if r.damage:
            print(f"rig report: {r.path} is damaged: {r.damage}; what could be read is "
                  "reported, the rest is listed as gaps", file=sys.stderr)
        if r.status != "done":
            print(f"rig report: {r.run_id} is {r.status} ({r.reason})", file=sys.stderr)
    if campaign.gaps:
        print(f"rig report: {len(campaign.gaps)} planned unit(s) gave no pull, listed in "
              f"units.csv and the page: " + ", ".join(f"{g.unit_id} ({g.what})"
                                                    for g in campaign.gaps[:5])
              + (" ..." if len(campaign.gaps) > 5 else ""), file=sys.stderr)
    for f in fit_rows:
        if f.parameter in ("V*", "V* (V -> 0)", "beta", "slope b") and f.value == f.value:
            value, err, unit = fit_value(f.value, f.stderr, f.unit)
            print(f"{f.fit} [{f.series} {f.vibration}]: {f.parameter} = {value:.4g} ± "
                  f"{err:.2g} {unit}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m rig.report``: the same as ``rig report``."""
    parser = argparse.ArgumentParser(prog="rig")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    return run(parser.parse_args(["report", *(sys.argv[1:] if argv is None else argv)]))
