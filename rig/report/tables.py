"""Per-unit records -> points over repeats, and the report's CSV tables.

- `points`: one `Point` per (intruder, vibration, velocity): mean, rms (the paper's error
  bar) and standard error of the force and of mu_eff; for a bead, F_b = F(wire + bead) -
  F(wire) paired with the wire's point at the same vibration and velocity, and its
  mu_eff = F_b / (pi D^2) / P(h).
- Steadiness: a pull whose force never reached a steady state (`PullRecord.steady` False)
  is left out of its point's mean when the point has a steady pull; a point with no
  steady pull is averaged over its pulls and marked not steady (``steady`` False, a
  bead point also when its wire partner is): the figures draw it hollow and grey, and
  `rig.report.fitting.fits` leaves it out of every fit and says so.
- `FitRow`: one fitted quantity, as `rig.report.fitting` makes them and fits.csv holds.
- `write_tables`: units.csv, points.csv and fits.csv, in the figures' units.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from rig.analysis import (
    Estimate,
    PointStats,
    Repeat,
    aggregate,
    bead_mu,
)
from rig.config import STANDARD_GRAVITY
from rig.report import columns
from rig.report.runs import Campaign, PullRecord

VELOCITY_RTOL = 1e-3  # pulls at one planned velocity differ only by the stage's quantisation


@dataclass(frozen=True)
class Point:
    """One (intruder, vibration, velocity) over its repeats; SI units, NaN when absent."""

    series: str
    intruder: str
    bead_diameter_m: float
    vibration: str
    level: float  # drive fraction 0..1 (mean over the pulls)
    velocity_m_s: float
    count: int
    n_not_steady: int
    force_n: float
    force_rms: float
    force_stderr: float
    mu_eff: float
    mu_rms: float
    mu_stderr: float
    bead_force_n: float
    bead_force_rms: float
    bead_force_stderr: float
    lid_height_m: float
    pressure_pa: float
    units: str  # the unit ids, ";"-separated
    steady: bool = True  # False: no pull of the point reached a steady state
    note: str = ""  # which pulls were left out of the mean, or why the point is not steady


@dataclass(frozen=True)
class FitRow:
    """One fitted parameter: ``fit`` names the model, ``series``/``vibration``/``velocity``
    the data it was fitted on."""

    fit: str
    series: str
    vibration: str
    velocity_m_s: float
    parameter: str
    value: float
    stderr: float
    unit: str
    n: int
    reduced_chi2: float
    p_value: float
    note: str
    definition: str = ""  # what the quantity is (DEFINITIONS), the paper's where it differs


def quantity_label(parameter: str, series: str, vibration: str, fit: str,
                   velocity_m_s: float = math.nan) -> str:
    """A fitted quantity's name, stable across campaigns and designs: "V* [wire 100 %]",
    "beta [wire 0 %, all velocities]", a bead's fit with its velocity."""
    where = " ".join(x for x in (series, vibration) if x)
    if fit.startswith("log mu"):
        where += ", " + fit.split(", ", 1)[-1]
    if series.startswith("bead") and math.isfinite(velocity_m_s):
        where += f", V = {velocity_m_s:.3g} m/s"
    return f"{parameter} [{where}]" if where else parameter


def _members(pulls: Sequence[PullRecord], p: PointStats) -> list[PullRecord]:
    return [r for r in pulls if r.series == p.intruder and r.vibration == p.vibration
            and math.isclose(r.velocity_m_s, p.velocity_m_s, rel_tol=VELOCITY_RTOL)]


def finite_mean(values: Iterable[float]) -> float:
    """The mean of the finite values (NaN when none)."""
    a = np.array([v for v in values if math.isfinite(v)], dtype=float)
    return float(a.mean()) if a.size else math.nan


def _steady_pulls(pulls: Sequence[PullRecord]) -> list[PullRecord]:
    """The pulls the points average: per (intruder, vibration, velocity) the steady ones,
    or all of them when none is steady (the point is then marked not steady)."""
    groups = aggregate((Repeat(r.series, r.vibration, r.velocity_m_s, 0.0) for r in pulls),
                       velocity_rtol=VELOCITY_RTOL)
    keep: dict[int, PullRecord] = {}
    for g in groups:
        mem = _members(pulls, g)
        for r in [r for r in mem if r.steady] or mem:
            keep[id(r)] = r
    return [r for r in pulls if id(r) in keep]


def _steadiness_note(mem: Sequence[PullRecord], used: Sequence[PullRecord]) -> str:
    bad = [r for r in mem if not r.steady]
    if not bad:
        return ""
    if len(bad) == len(mem):
        why = "; ".join(dict.fromkeys(r.note or "not steady" for r in bad))
        return (f"NOT steady: none of its {len(mem)} pull(s) reached a steady state "
                f"({why}); left out of the fits")
    return (f"{len(bad)} of {len(mem)} pulls not steady, left out of the mean: "
            + ", ".join(r.unit_id for r in bad))


def points(campaign: Campaign) -> list[Point]:
    """Aggregate the campaign's pulls over repeats (see the module doc)."""
    every = campaign.pulls
    pulls = _steady_pulls(every)
    forces = aggregate(
        (Repeat(r.series, r.vibration, r.velocity_m_s, r.force_n, r.force_stderr)
         for r in pulls), velocity_rtol=VELOCITY_RTOL)
    mus = {(m.intruder, m.vibration, round(m.velocity_m_s, 12)): m for m in aggregate(
        (Repeat(r.series, r.vibration, r.velocity_m_s, r.mu_eff, r.mu_stderr)
         for r in pulls if r.intruder != "bead"), velocity_rtol=VELOCITY_RTOL)}
    wire = [f for f in forces if f.intruder == "wire"]
    wire_steady = {(w.vibration, round(w.velocity_m_s, 12)):
                   any(r.steady for r in _members(pulls, w)) for w in wire}
    out: list[Point] = []
    for f in forces:
        mem = _members(pulls, f)
        everyone = _members(every, f)
        first = mem[0]
        steady = any(r.steady for r in mem)
        note = _steadiness_note(everyone, mem)
        lid = finite_mean(r.lid_height_m for r in mem)
        pres = finite_mean(r.pressure_pa for r in mem)
        mu = mus.get((f.intruder, f.vibration, round(f.velocity_m_s, 12)))
        mu_v, mu_r, mu_s = (mu.mean, mu.rms, mu.stderr) if mu is not None else (math.nan,) * 3
        fb = fb_r = fb_s = math.nan
        if first.intruder == "bead":
            partner = next((w for w in wire if w.vibration == f.vibration and math.isclose(
                w.velocity_m_s, f.velocity_m_s, rel_tol=VELOCITY_RTOL)), None)
            if partner is not None:
                fb = f.mean - partner.mean
                fb_r = math.hypot(f.rms, partner.rms)
                fb_s = math.hypot(f.stderr, partner.stderr)
                phi = finite_mean(r.phi for r in mem)
                est = bead_mu(Estimate(fb, fb_s, float(f.count), "F_b"), first.bead_diameter_m,
                              campaign.cell, phi=phi if math.isfinite(phi) else None)
                mu_v, mu_s = est.value, est.stderr
                mu_r = fb_r * (est.value / fb) if fb != 0 else math.nan
                if not wire_steady[(partner.vibration, round(partner.velocity_m_s, 12))]:
                    steady = False
                    note = "; ".join(filter(None, [
                        note, "NOT steady: its wire-alone partner point (F_b = F(wire + "
                        "bead) - F(wire)) has no steady pull; left out of the fits"]))
        out.append(Point(
            series=f.intruder, intruder=first.intruder, bead_diameter_m=first.bead_diameter_m,
            vibration=str(f.vibration), level=finite_mean(r.drive_fraction for r in mem),
            velocity_m_s=f.velocity_m_s, count=f.count,
            n_not_steady=sum(1 for r in everyone if not r.steady), force_n=f.mean,
            force_rms=f.rms, force_stderr=f.stderr, mu_eff=mu_v, mu_rms=mu_r, mu_stderr=mu_s,
            bead_force_n=fb, bead_force_rms=fb_r, bead_force_stderr=fb_s, lid_height_m=lid,
            pressure_pa=pres, units=";".join(r.unit_id for r in mem), steady=steady,
            note=note,
        ))
    return out


def curves(pts: Sequence[Point], series: str) -> dict[str, list[Point]]:
    """The points of one intruder series per vibration level, sorted by velocity, the
    levels in increasing drive."""
    by: dict[str, list[Point]] = {}
    for p in pts:
        if p.series == series:
            by.setdefault(p.vibration, []).append(p)
    for v in by.values():
        v.sort(key=lambda p: p.velocity_m_s)
    return dict(sorted(by.items(), key=lambda kv: (finite_mean(p.level for p in kv[1]), kv[0])))


def mm_s(v: float) -> str:
    """A velocity in m/s written in mm/s, as every note and figure gives it."""
    return f"{float(v) * 1e3:.3g}"


# ---- CSV --------------------------------------------------------------------------------
UNIT_COLUMNS = ("run_id", "unit_id", "attempt", "label", "intruder", "bead_diameter_m",
                "vibration", "drive_fraction", "velocity_m_s", "repeat", "travel_m",
                "window_start_m", "window_end_m", "steady", "force_n", "force_stderr",
                "force_n_eff", "lid_height_m", "phi", "pressure_pa", "mu_eff", "mu_stderr",
                "accel_rms_m_s2", "note", "window_rule")


def _fmt(v: object) -> object:
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.6g}"
    return v


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([_fmt(v) for v in r])
    return path


def unit_rows(campaign: Campaign) -> tuple[list[str], list[list[object]]]:
    """One row per unit: every pull, then every gap (``note`` says what is missing)."""
    header = [*UNIT_COLUMNS]
    rows: list[list[object]] = []
    for r in sorted(campaign.pulls, key=lambda r: (r.run_id, r.unit_id)):
        d = asdict(r)
        rows.append([d[c] for c in UNIT_COLUMNS])
    for g in campaign.gaps:
        row: list[object] = [""] * len(UNIT_COLUMNS)
        row[0], row[1], row[3] = g.run_id, g.unit_id, g.label
        row[UNIT_COLUMNS.index("note")] = f"GAP: {g.what}"
        rows.append(row)
    return header, rows


def write_tables(out: Path, campaign: Campaign, pts: Sequence[Point],
                 fit_rows: Sequence[FitRow]) -> list[Path]:
    """units.csv, points.csv, fits.csv in ``out``; frequency-response.csv when the runs
    hold frequency responses (figure 2's data). The people's units (`rig.report.columns`):
    velocities in mm/s, lengths in mm, accelerations in g, the unit in every name."""
    header, rows = unit_rows(campaign)
    pnames = [f.name for f in fields(Point)]
    fnames = [f.name for f in fields(FitRow)]
    extra = []
    if campaign.responses:
        extra.append(write_csv(
            out / "frequency-response.csv",
            ["run_id", "unit_id", "frequency_hz", "accel_rms_g"],
            ([r.run_id, r.unit_id, float(f), float(a) / STANDARD_GRAVITY]
             for r in campaign.responses
             for f, a in zip(r.frequency_hz, r.rms_m_s2, strict=True))))
    return [*extra,
        write_csv(out / "units.csv", *columns.table(header, rows)),
        write_csv(out / "points.csv", *columns.table(
            pnames, ([getattr(p, n) for n in pnames] for p in pts))),
        write_csv(out / "fits.csv", *columns.fit_table(
            fnames, ([getattr(f, n) for n in fnames] for f in fit_rows))),
    ]
