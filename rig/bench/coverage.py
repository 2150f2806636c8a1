"""The coverage of the report's stated errors on the simulated rig, with changed physics.

``python -m rig.bench coverage [--out DIR] [--workers K] [--seed0 S] [--campaigns wire=N,...]
[--physics physics-default,...] [--refit] [--table-only] [--quick]``

Runs `rig sim ensemble` on the three short campaigns of tests/protocols/ (coverage-wire:
V*, V* (V -> 0), the log law, beta_est; coverage-bead: F_b against D and mu_eff ~ D^p;
coverage-vanishing: the level where the threshold vanishes), each under the built-in
physics and the two changed ones (tests/protocols/physics-a.yaml, physics-b.yaml), seeds
from 100, then prints the table README "Coverage of the stated errors" quotes: per
quantity and physics, the campaigns, how far the fit's estimand (the same fit on the
model's noise-free means, `rig.ensemble.truth`) lies from the model's parameter (what
the quantity's definition costs on this design), the bias against the truth in units of
the scatter, the scatter against the stated error, and the fraction of campaigns whose
1-sigma interval covers the truth and the estimand (68.3 % for an honest error), with
its binomial error. Campaigns already in DIR
are not run again: the same command resumes, or only prints the table; ``--refit`` runs
none and fits their stored points again (after a change of the report's fit rules).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from rig.report.tables import quantity_label

ROOT = Path(__file__).resolve().parents[2]
PROTOCOLS = ROOT / "tests" / "protocols"
#: protocol -> campaigns per physics variant
CAMPAIGNS = {"wire": 40, "bead": 30, "vanishing": 8}
PHYSICS = ("physics-default", "physics-a", "physics-b")
SEED0 = 100
P68 = 0.6827


def command(name: str, n: int, out: Path, workers: int, refit: bool = False,
            seed0: int = SEED0, physics: tuple[str, ...] = PHYSICS) -> list[str]:
    args = ["sim", "ensemble", *(["--refit"] if refit else []),
            str(PROTOCOLS / f"coverage-{name}.yaml"), "-n", str(n),
            "--workers", str(workers), "--seed0", str(seed0), "--out", str(out / name)]
    for p in physics:
        args += ["--sim-config", str(PROTOCOLS / f"{p}.yaml")]
    return args


def _campaigns(text: str) -> dict[str, int]:
    """``wire=80,bead=80,vanishing=24`` -> campaigns per physics, over the defaults."""
    out = dict(CAMPAIGNS)
    for part in filter(None, text.split(",")):
        name, _, n = part.partition("=")
        if name.strip() not in CAMPAIGNS or not n.strip().isdigit() or int(n) < 1:
            raise SystemExit(f"--campaigns {text!r}: NAME=N with NAME one of "
                             f"{', '.join(CAMPAIGNS)} and N >= 1")
        out[name.strip()] = int(n)
    return out


def rows(out: Path) -> list[dict[str, str]]:
    table = []
    for name in CAMPAIGNS:
        path = out / name / "ensemble.csv"
        if path.exists():
            with path.open(newline="") as fh:
                table += list(csv.DictReader(fh))
    return table


def _f(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def row_label(r: dict[str, str]) -> str:
    """The quantity's name, as `rig plan` gives it (a row of ensemble.csv)."""
    return quantity_label(r["parameter"], r["series"], r["vibration"], r["fit"],
                          _f(r.get("velocity_m_s", "")))


def markdown(table: list[dict[str, str]]) -> str:
    """The README's table: one line per quantity and physics with a truth."""
    lines = ["| quantity | physics | n | truth | estimand - truth | bias / sd | "
             "sd / stated error | coverage (truth) | coverage (estimand) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(table, key=lambda r: (row_label(r), r["variant"])):
        n = int(r["n"] or 0)
        if n < 3 or not math.isfinite(_f(r["truth"])):
            continue
        sd, bias = _f(r["sd"]), _f(r["bias"])
        cov, ce = _f(r["coverage"]), _f(r["coverage_err"])
        cove = _f(r["coverage_estimand"])
        unit = r["unit"]
        scale, shown = (1e3, "mm/s") if unit == "m/s" else (1.0, unit)
        t = _f(r["truth"])
        truth = f"{t * scale:.4g} {shown}".strip() + f" ({r['truth_kind']})"
        est = _f(r.get("estimand", ""))
        definition = (f"{(est - t) / abs(t):+.1%}" if r["truth_kind"] == "model" and t
                      and math.isfinite(est) else "-")
        lines.append(
            f"| {row_label(r)} | {r['variant'].removeprefix('physics-')} | {n} | {truth} | "
            f"{definition} | {bias / sd:+.2f} | {_f(r['sd_over_stderr']):.2f} | "
            f"{cov:.0%} ± {ce:.0%} | {cove:.0%} |".replace("nan%", "-"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rig.bench coverage",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("coverage-ensembles"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--quick", action="store_true",
                        help="3 campaigns per protocol and physics (a smoke test)")
    parser.add_argument("--refit", action="store_true",
                        help="run no campaign: fit the stored points again with the "
                             "report's current fits, then print the table")
    parser.add_argument("--table-only", action="store_true",
                        help="print the table of what DIR holds, run nothing")
    parser.add_argument("--seed0", type=int, default=SEED0,
                        help=f"campaign i has sim seed SEED0 + i (default {SEED0})")
    parser.add_argument("--campaigns", default="", metavar="NAME=N,...",
                        help="campaigns per physics, e.g. wire=80,bead=80,vanishing=24 "
                             f"(default {','.join(f'{k}={v}' for k, v in CAMPAIGNS.items())})")
    parser.add_argument("--physics", default=",".join(PHYSICS), metavar="NAME,...",
                        help="the physics variants, tests/protocols/NAME.yaml (default "
                             f"{','.join(PHYSICS)})")
    args = parser.parse_args(argv)
    from rig.cli import main as rig

    counts = _campaigns(args.campaigns)
    physics = tuple(x.strip() for x in args.physics.split(",") if x.strip())
    for ph in physics:
        if not (PROTOCOLS / f"{ph}.yaml").is_file():
            raise SystemExit(f"--physics: no {PROTOCOLS / (ph + '.yaml')}")
    if not args.table_only:
        for name, n in counts.items():
            code = rig(command(name, 3 if args.quick else n, args.out, args.workers,
                               args.refit, args.seed0, physics))
            if code not in (0, 1):  # 1: some campaign failed, recorded in its result
                return code
    print(markdown(rows(args.out)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
