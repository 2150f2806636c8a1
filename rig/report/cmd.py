"""``rig report RUN... [--out DIR]``: run files -> CSV tables, figures and one HTML page.

Works on finished, interrupted and still-running runs: what is there is reported, the
planned units that gave nothing are listed as gaps. Exits 0, or 2 with one line per
problem when an input cannot be read as a run file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rig.errors import RigError


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``report`` subcommand on an argparse subparsers object."""
    p = sub.add_parser("report", help="analyse run files: CSV tables, the paper's figures "
                                      "and one HTML page")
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
                problems.append(f"{p}: a directory with no run file (*.h5)")
            files.extend(found)
        elif p.exists():
            files.append(p)
        else:
            problems.append(f"{p}: no such file")
    return files, problems


def run(args: argparse.Namespace) -> int:
    """Make the report; 0, or 2 with a message on stderr for unreadable input."""
    from rig.report.figures import write_figures
    from rig.report.page import write_page
    from rig.report.runs import Geometry, Options, ReportError, load_campaign
    from rig.report.tables import fits, points, write_tables

    files, problems = _expand(list(args.runs))
    geo_args = (args.grain_mass, args.cell_length, args.cell_width)
    if any(a is not None for a in geo_args) and not all(a is not None for a in geo_args):
        problems.append("--grain-mass, --cell-length and --cell-width go together")
    if problems:
        for msg in problems:
            print(f"rig report: {msg}", file=sys.stderr)
        return 2
    geometry = (Geometry(args.grain_mass, args.cell_length, args.cell_width, args.lid_offset)
                if args.grain_mass is not None else None)
    options = Options(geometry, args.wire_scale, args.bead_scale)
    try:
        campaign = load_campaign(files, options)
    except ReportError as exc:
        print(f"rig report: {exc}", file=sys.stderr)
        return 2
    except RigError as exc:  # a storage error the reader did not wrap
        print(f"rig report: {exc}", file=sys.stderr)
        return 2
    out: Path = args.out
    pts = points(campaign)
    fit_rows = fits(pts)
    written = write_tables(out, campaign, pts, fit_rows)
    figs = write_figures(out, campaign, pts, fit_rows)
    page = write_page(out / "report.html", campaign, pts, fit_rows, figs)
    for path in [*written, *figs.values(), page]:
        print(path)
    for r in campaign.runs:
        if r.status != "done":
            print(f"rig report: {r.run_id} is {r.status} ({r.reason})", file=sys.stderr)
    if campaign.gaps:
        print(f"rig report: {len(campaign.gaps)} planned unit(s) gave no pull, listed in "
              f"units.csv and the page: " + ", ".join(f"{g.unit_id} ({g.what})"
                                                    for g in campaign.gaps[:5])
              + (" ..." if len(campaign.gaps) > 5 else ""), file=sys.stderr)
    for f in fit_rows:
        if f.parameter in ("V*", "V* (V -> 0)", "beta", "slope b") and f.value == f.value:
            print(f"{f.fit} [{f.series} {f.vibration}]: {f.parameter} = {f.value:.4g} ± "
                  f"{f.stderr:.2g} {f.unit}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m rig.report`` until ``rig report`` is wired into rig.cli."""
    parser = argparse.ArgumentParser(prog="rig")
    sub = parser.add_subparsers(dest="command", required=True)
    add_parser(sub)
    return run(parser.parse_args(["report", *(sys.argv[1:] if argv is None else argv)]))
