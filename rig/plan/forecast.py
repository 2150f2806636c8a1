"""The forecast: the expected 1-sigma error of every quantity the report fits.

Monte Carlo through the report's own code: each draw makes one synthetic campaign of
the design (every unit a pull drawn from the `MeasurementModel`), turns it into points
with `rig.report.tables.points` and fits them with `rig.report.fitting.fits`, whatever
those become. Over the draws (seeded), each fitted quantity's standard deviation is its
forecast error; the mean of the errors the report states is given beside it, and a fit
the design cannot support is given with the report's own reason (the note of its row)
and how often it failed.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats

from rig.analysis import Estimate
from rig.analysis.derived import wire_mu
from rig.plan.design import PullSpec, design
from rig.plan.model import MeasurementModel, PullModel
from rig.report.fitting import LEFT_OUT, fits
from rig.report.runs import Campaign, PullRecord
from rig.report.tables import FitRow, points, quantity_label
from rig.vocabulary.plan import Plan


@dataclass(frozen=True)
class Quantity:
    """One fitted quantity's forecast over the draws."""

    key: str  # "V* [wire 100 %]", "beta [wire 0 %, all velocities]"
    parameter: str  # the report's parameter name ("V*", "beta", "slope b" ...)
    unit: str
    mean: float  # mean fitted value over the draws that gave one
    sd: float  # forecast 1-sigma error: sd of the fitted value over the draws
    stated: float  # mean of the error the report states
    fitted: int  # draws that gave a finite value
    draws: int
    note: str  # the report's note (range, method), or why it is not fitted
    vibration: str = ""  # the level its fit reads ("" for a fit across levels)
    #: the relative standard error of ``sd`` from the draws alone (`sd_relative_se`): a
    #: forecast error is a Monte Carlo estimate, 5 % uncertain at 200 draws
    sd_rel_se: float = math.nan

    @property
    def relative(self) -> float:
        return self.sd / abs(self.mean) if self.mean and math.isfinite(self.mean) else math.nan


@dataclass(frozen=True)
class Forecast:
    quantities: tuple[Quantity, ...]
    draws: int
    seed: int

    def get(self, key: str) -> Quantity | None:
        return next((q for q in self.quantities if q.key == key), None)


def sd_relative_se(values: np.ndarray) -> float:
    """The relative standard error of the sample sd of ``values``: sqrt(Var(s^2)) / (2 s^2)
    with Var(s^2) from the sample's fourth moment, (m4 - s^4 (n - 3) / (n - 1)) / n. For
    normal draws that is 1 / sqrt(2 (n - 1)); a fit whose value jumps between two ranges
    (heavy tails) has more."""
    n = values.size
    if n < 4:
        return math.nan
    kurt = float(stats.kurtosis(values, fisher=False, bias=True))  # m4 / m2^2
    if not math.isfinite(kurt):
        return math.nan
    return 0.5 * math.sqrt(max(kurt - (n - 3) / (n - 1), 0.0) / n)


def quantity_key(row: FitRow) -> str:
    """A stable name of a fitted quantity across draws and designs."""
    return quantity_label(row.parameter, row.series, row.vibration, row.fit,
                          row.velocity_m_s)


def _record(spec: PullSpec, pm: PullModel, force: float, stderr: float, i: int,
            mu_per_n: float | None) -> PullRecord:
    """One synthetic pull as the report reads it from a run file (``mu_per_n``: the
    wire's mu_eff per newton of force, `wire_mu` of 1 N; None for a bead)."""
    mu = _est(force * mu_per_n, abs(stderr * mu_per_n)) if mu_per_n is not None else None
    return PullRecord(
        run_id="plan", unit_id=f"{spec.series}-{spec.vibration}-{spec.velocity_m_s:.6g}-{i}",
        attempt=1, index=i, label="", intruder=spec.intruder,
        bead_diameter_m=spec.bead_diameter_m, vibration=spec.vibration,
        vibration_kind=spec.drive.kind, vibration_value=spec.drive.value,
        drive_fraction=spec.drive.value if spec.drive.kind == "fraction" else math.nan,
        velocity_m_s=spec.velocity_m_s, repeat=i + 1, travel_m=spec.distance_m,
        window_start_m=pm.window_start_m, window_end_m=pm.window_start_m + pm.window_m,
        steady=pm.steady, window_rule="plan", force_n=force, force_stderr=stderr,
        force_n_eff=pm.window_m / pm.corr_length_m if pm.corr_length_m > 0 else math.nan,
        lid_height_m=math.nan, phi=pm.phi, pressure_pa=pm.pressure_pa,
        mu_eff=mu.value if mu is not None else math.nan,
        mu_stderr=mu.stderr if mu is not None else math.nan, accel_rms_m_s2=math.nan,
        note="" if pm.steady else f"not steady: {pm.note}")


def _est(value: float, stderr: float) -> Estimate:
    return Estimate(value, stderr, math.nan, "plan")


def _stream(seed: int, draw: int, spec: PullSpec) -> np.random.Generator:
    """The random numbers of one pull kind in one draw: the same for a variant that keeps
    the kind (common random numbers), so variants differ by the design, not by the
    Monte Carlo's luck."""
    key = zlib.crc32(f"{spec.series}|{spec.vibration}|{spec.velocity_m_s:.9g}".encode())
    return np.random.default_rng([seed, draw, key])


def _pull_model(spec: PullSpec, model: MeasurementModel) -> tuple[PullModel, float | None]:
    """The model of one pull kind and its mu_eff per newton (the same in every draw)."""
    pm = model.pull(spec)
    per_n = wire_mu(_est(1.0, 0.0), model.cell, phi=pm.phi).value \
        if spec.intruder != "bead" else None
    return pm, per_n


def _campaign(specs: Sequence[PullSpec], pms: Sequence[tuple[PullModel, float | None]],
              model: MeasurementModel, seed: int, draw: int) -> Campaign:
    """One campaign of the design drawn from the model (draw ``draw`` of ``seed``)."""
    c = Campaign(cell=model.cell)
    for spec, (pm, per_n) in zip(specs, pms, strict=True):
        z = _stream(seed, draw, spec).standard_normal((spec.repeats, 2))
        for i in range(spec.repeats):
            z1, z2 = z[i]
            within = pm.within if math.isfinite(pm.within) else 0.0
            f = pm.force_n * (max(0.1, 1.0 + pm.run_scatter * z1) * (1.0 + pm.bias)
                              + within * z2)
            c.pulls.append(_record(spec, pm, f, pm.force_n * within, len(c.pulls), per_n))
    return c


def forecast(protocol: Sequence[PullSpec] | Plan | str | Path, model: MeasurementModel, *,
             draws: int = 200, seed: int = 0) -> Forecast:
    """Per-quantity forecast errors of a protocol (see the module doc): its file (checked
    as ``rig validate`` does, against its own ``rig:``), its `Plan`, or its design."""
    if isinstance(protocol, str | Path):
        from rig.protocol.load import load_protocol

        protocol = load_protocol(protocol)
    specs = design(protocol) if isinstance(protocol, Plan) else list(protocol)
    values: dict[str, list[float]] = {}
    stated: dict[str, list[float]] = {}
    meta: dict[str, FitRow] = {}
    reasons: dict[str, dict[str, int]] = {}
    pms = [_pull_model(s, model) for s in specs]
    for d in range(draws):
        for row in fits(points(_campaign(specs, pms, model, seed, d))):
            if row.fit == LEFT_OUT:
                continue
            key = quantity_key(row)
            meta.setdefault(key, row)
            if math.isfinite(row.value):
                values.setdefault(key, []).append(row.value)
                stated.setdefault(key, []).append(row.stderr)
                meta[key] = row
            else:
                r = reasons.setdefault(key, {})
                r[row.note] = r.get(row.note, 0) + 1
    out = []
    for key, row in meta.items():
        v = np.array(values.get(key, []), dtype=float)
        s = np.array(stated.get(key, []), dtype=float)
        why = reasons.get(key, {})
        note = row.note
        if why:
            top = max(why, key=why.__getitem__)
            note = (f"not fitted in {sum(why.values())} of {draws} draws: {top}"
                    + (f"; {note}" if v.size else ""))
        out.append(Quantity(
            key=key, parameter=row.parameter, unit=row.unit,
            mean=float(v.mean()) if v.size else math.nan,
            sd=float(v.std(ddof=1)) if v.size > 1 else math.nan,
            stated=float(np.nanmean(s)) if s.size and np.any(np.isfinite(s)) else math.nan,
            fitted=int(v.size), draws=draws, note=note, vibration=row.vibration,
            sd_rel_se=sd_relative_se(v)))
    return Forecast(tuple(out), draws, seed)
