"""The measurement model: what one pull of a `PullSpec` yields, before anything runs.

A pull's steady mean force is

    F = F_true(intruder, level, V) * (1 + s z1) * (1 + b) + F_true * e * z2

with ``s`` the run-to-run scatter of the steady force (one draw per pull: a fresh
preparation, a fresh packing), ``b`` the leftover of the start-up overshoot inside the
report's steady window, and ``e`` the within-pull error of the window's mean (its
blocking error, set by the noise, its correlation and the window's length). The window
is the report's own (`rig.analysis.steady`, the wire's 1 mm and the bead's d / 3
scales of `rig.report.runs`), so a pull too short for the rule is "not steady" and the
report leaves its point out of every fit.

Two sources of the parameters, each recorded in `MeasurementModel.sources`:
- `sim_model`: the simulated rig's physics (`simulators.packing`): F_true from its drag
  model, s = ``run_scatter``, the overshoot terms from ``*_overshoot`` and
  ``*_relax_length``, and e measured by the report's window rule on force traces the
  simulator's signal generator draws (sawtooth, vibrated fluctuations, sensor noise
  after the recorder's decimation).
- `runs_model`: earlier run files of the same rig (`rig.report.runs.load_campaign`):
  F_true interpolated between the measured points (log-log), s from the scatter of the
  repeats less their own errors, e from each pull's stated error scaled to the new
  window's length, the overshoot from the stored traces' peaks.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig.analysis import AnalysisError
from rig.analysis.derived import Cell, pressure
from rig.analysis.steady import analyse_pull
from rig.errors import ConfigError
from rig.plan.design import PullSpec
from rig.report.runs import WIRE_STEADY_AFTER_M
from rig.vocabulary.values import Vibration, auto_rate, format_velocity

#: The steady-window rule's overshoot scale of the wire (`rig.report.runs`' default).
WIRE_SCALE_M = WIRE_STEADY_AFTER_M / 3.0
MIN_SKIP, MARGIN, MIN_LENGTH = 1.0, 2.0, 3.0  # rig.analysis.steady's defaults, in scales


class PlanError(ConfigError):
    """Bad input to ``rig plan`` (a target, a run file that cannot serve): exit 2."""


@dataclass(frozen=True)
class PullModel:
    """What one pull of a spec yields (relative quantities are of ``force_n``)."""

    force_n: float  # expected steady force on the probe (wire + bead)
    phi: float
    pressure_pa: float
    run_scatter: float  # relative rms of the steady force between pulls
    within: float  # relative standard error of one pull's steady mean
    bias: float  # relative leftover of the overshoot in the window
    overshoot: float  # relative overshoot at the pull's start (peak over steady)
    window_start_m: float  # travel where the report's window starts
    window_m: float  # the window's length
    corr_length_m: float  # correlation length of the within-pull fluctuations
    steady: bool  # whether the report's rule finds a steady state
    note: str = ""


@dataclass(frozen=True)
class MeasurementModel:
    """Parameters of the forecast and where each came from (``sources``)."""

    origin: str  # "simulated rig physics (...)" or "run files: ..."
    run_scatter: float
    wire_scale_m: float
    bead_scale_m: float
    cell: Cell
    sources: dict[str, str]
    pull: Callable[[PullSpec], PullModel] = field(repr=False, compare=False)
    levels_known: tuple[str, ...] | None = None  # None: any level (the simulator)

    def parameters(self) -> list[tuple[str, str, str]]:
        """(name, value, source) rows for the output."""
        rows = [("origin", self.origin, ""),
                ("run scatter s", f"{self.run_scatter * 100:.2f} % per pull",
                 self.sources.get("run_scatter", "")),
                ("steady-window scale", f"wire {self.wire_scale_m * 1e3:g} mm, bead "
                 f"{self.bead_scale_m * 1e3:.3g} mm", "rig.report.runs defaults "
                 "(the report's rule, rig.analysis.steady)")]
        rows += [(k, v, self.sources.get(k + ":src", "")) for k, v in self.sources.items()
                 if not k.endswith(":src") and k != "run_scatter"]
        return rows


def _leftover(terms: Sequence[tuple[float, float]], s0: float, s1: float) -> float:
    """Mean over the window [s0, s1] of sum a exp(-s / L) (relative amplitudes a)."""
    if s1 <= s0:
        return 0.0
    return sum(a * length / (s1 - s0) * (math.exp(-s0 / length) - math.exp(-s1 / length))
               for a, length in terms)


# ---- from the simulated rig's physics ---------------------------------------------------
def sim_model(sim_config: str | Path | None = None, *, max_drive_vpp: float = 5.0,
              force_rate_hz: float = 1000.0, traces: int = 3, seed: int = 0
              ) -> MeasurementModel:
    """The model of the simulated rig (`rig run --sim [--sim-config FILE]`)."""
    from rig.simulated import load_sim_config
    from simulators.packing import PackingModel, Pull, accel_rms

    cfg = load_sim_config(sim_config)
    params = cfg.packing
    quiet = params.replace(force_noise=0.0)  # the probe's noise added after decimation
    model = PackingModel(quiet, seed=seed)
    cell = Cell(S_t=params.wire_surface, h=cfg.depth_m, d=params.grain_diameter,
                rho=params.grain_density, phi=0.6)
    bead_scale = cell.d / 3.0
    phi = model.prepared().phi(params)
    cache: dict[tuple[object, ...], PullModel] = {}

    def voltage(v: Vibration) -> float:
        if v.kind == "fraction":
            return cfg.drive.model_voltage(v.value * max_drive_vpp, params)
        if v.kind == "volts":
            return cfg.drive.model_voltage(v.value, params)
        # rms: the engine calibrates the drive to it; invert the linear response
        full = float(accel_rms(params, params.drive_frequency_ref, params.drive_voltage_max))
        return params.drive_voltage_max * v.value / full

    def pull(spec: PullSpec) -> PullModel:
        key = (spec.intruder, spec.bead_diameter_m, spec.drive, round(spec.velocity_m_s, 12),
               round(spec.distance_m, 9))
        hit = cache.get(key)
        if hit is not None:
            return hit
        volts = voltage(spec.drive)
        d = spec.bead_diameter_m if spec.intruder == "bead" else None
        rms = float(accel_rms(params, params.drive_frequency_ref, volts))
        drag = model.drag.steady(spec.velocity_m_s, rms, bead_diameter=d, depth=cfg.depth_m)
        total = drag.total
        scale = bead_scale if d else WIRE_SCALE_M
        terms = [(params.wire_overshoot * drag.wire / total, params.wire_relax_length)]
        if d:
            terms.append((params.bead_overshoot * drag.bead / total, params.bead_relax_length))
        stored = auto_rate(spec.velocity_m_s, force_rate_hz)
        m = max(1, round(force_rate_hz / stored))
        sensor = params.force_noise / math.sqrt(m)
        n = max(round(spec.distance_m / spec.velocity_m_s * stored), 8)
        rng = np.random.default_rng([seed, n, int(spec.velocity_m_s * 1e9)])
        rel, starts, lengths, corr, steady = [], [], [], [], []
        note = ""
        for k in range(traces):
            p = Pull(0.0, spec.velocity_m_s, voltage=volts, bead_diameter=d,
                     depth=cfg.depth_m, travel=spec.distance_m, realization=10_000 + k)
            f = model.signals.force_samples(p, 0, n, stored) + sensor * rng.standard_normal(n)
            x = np.minimum(np.arange(n) / stored * spec.velocity_m_s, spec.distance_m)
            try:
                res = analyse_pull(x, f, overshoot_scale_m=scale, dt=None)
            except AnalysisError as exc:
                note = f"no steady window: {exc}"
                break
            w = res.window
            mean = model.signals.steady_force(p)
            rel.append(res.force.stderr / mean)
            s0 = float(x[w.start_index])
            starts.append(s0)
            lengths.append(float(x[w.end_index - 1]) - s0)
            ne = res.force.n_eff
            corr.append(lengths[-1] / ne if ne and ne > 0 else math.nan)
            steady.append(bool(w.steady) and "too short" not in w.rule)
            if not w.steady:
                note = w.rule.split("; ")[-1]
        if not rel:
            out = PullModel(total, phi, drag.pressure, params.run_scatter, math.nan, 0.0,
                            terms[0][0], math.nan, 0.0, math.nan, False, note)
        else:
            s0, length = float(np.median(starts)), float(np.median(lengths))
            out = PullModel(
                force_n=total, phi=phi, pressure_pa=drag.pressure,
                run_scatter=params.run_scatter,
                within=float(np.sqrt(np.mean(np.square(rel)))),
                bias=_leftover(terms, s0, s0 + length),
                overshoot=sum(a for a, _ in terms), window_start_m=s0, window_m=length,
                corr_length_m=float(np.nanmedian(corr)) if np.any(np.isfinite(corr))
                else math.nan,
                steady=sum(steady) * 2 > len(steady), note="" if sum(steady) * 2 > len(
                    steady) else note)
        cache[key] = out
        return out

    where = str(sim_config) if sim_config else "simulators.packing.PackingParams defaults"
    sources = {
        "run_scatter": f"PackingParams.run_scatter ({where}): one draw per pull",
        "curve": f"simulators.packing DragModel (spring-block <F~>, mu(V)); V* = "
                 f"{format_velocity(params.linear_velocity)}, wire beta "
                 f"{params.wire_beta:g}, gamma_max {params.gamma_max:g}",
        "curve:src": where,
        "overshoot": f"wire {params.wire_overshoot:g} over {params.wire_relax_length * 1e3:g}"
                     f" mm, bead {params.bead_overshoot:g} over "
                     f"{params.bead_relax_length * 1e3:g} mm",
        "overshoot:src": "PackingParams.*_overshoot, *_relax_length; its leftover in the "
                         "window enters each pull",
        "within-pull noise": f"sawtooth {params.slip_amplitude:g} per "
                             f"{params.slip_spacing * 1e3:g} mm (no vibration), fluctuation "
                             f"{params.vibrated_fluctuation:g} over "
                             f"{params.fluctuation_length * 1e3:g} mm (full drive), probe "
                             f"{params.force_noise:g} N rms",
        "within-pull noise:src": f"the report's window and blocking error on {traces} "
                                 "simulated force traces per pull kind (seeded)",
        "packing": f"prepared, phi = {phi:.4f}, P(h) from the lid and depth "
                   f"{cfg.depth_m * 1e3:g} mm",
        "packing:src": "simulators.packing.prepared_state: packing history (compaction "
                       "between pulls, a short preparation) is not modelled",
    }
    return MeasurementModel(origin=f"simulated rig physics ({where})",
                            run_scatter=params.run_scatter, wire_scale_m=WIRE_SCALE_M,
                            bead_scale_m=bead_scale, cell=cell, sources=sources, pull=pull)


# ---- from earlier run files -------------------------------------------------------------
def runs_model(paths: Sequence[str | Path]) -> MeasurementModel:
    """The model of the rig that wrote ``paths`` (see the module doc)."""
    from rig.report.runs import ReportError, load_campaign, read_trace
    from rig.report.tables import points

    try:
        campaign = load_campaign([Path(p) for p in paths])
    except ReportError as exc:
        raise PlanError(f"--from: {exc}") from None
    pulls = [r for r in campaign.pulls if r.steady and r.force_n > 0]
    if not pulls:
        raise PlanError(f"--from {' '.join(map(str, paths))}: no steady pull in the run "
                        "files to learn the rig from; give runs with steady pulls or --sim")
    cell = campaign.cell
    bead_scale = cell.d / 3.0
    pts = [p for p in points(campaign) if p.steady]
    # run scatter: relative variance between repeats less the pulls' own
    num = dof = 0.0
    for p in pts:
        mem = [r for r in pulls if r.series == p.series and r.vibration == p.vibration
               and math.isclose(r.velocity_m_s, p.velocity_m_s, rel_tol=1e-3)]
        if len(mem) < 2 or not p.force_n > 0:
            continue
        f = np.array([r.force_n for r in mem])
        own = float(np.mean(np.square([r.force_stderr / r.force_n for r in mem])))
        num += (len(mem) - 1) * max(float(np.var(f, ddof=1)) / p.force_n**2 - own, 0.0)
        dof += len(mem) - 1
    if dof == 0:
        raise PlanError(f"--from {' '.join(map(str, paths))}: no point has 2 repeats, so "
                        "the run-to-run scatter cannot be estimated; give runs with "
                        "repeats or --sim")
    scatter = math.sqrt(num / dof)
    by: dict[tuple[str, str], list] = {}
    for r in pulls:
        by.setdefault((r.series, r.vibration), []).append(r)
    # overshoot: peak of the stored traces over the steady mean (a few per series)
    over: dict[str, float] = {}
    for series in {r.series for r in pulls}:
        peaks = []
        for r in [r for r in pulls if r.series == series][:6]:
            tr = read_trace(campaign, r)
            scale = bead_scale if r.intruder == "bead" else WIRE_SCALE_M
            if tr is None:
                continue
            x, f = tr
            head = f[(x - x[0]) < 3 * scale]
            if head.size >= 8:
                k = max(head.size // 12, 1)
                peak = max(float(np.mean(head[i:i + k])) for i in range(0, head.size - k + 1, k))
                peaks.append(peak / r.force_n - 1.0)
        over[series] = float(np.median(peaks)) if peaks else 0.0
    levels = tuple(sorted({r.vibration for r in pulls}))

    def curve(rows: list, v: float) -> tuple[float, float, str]:
        """(force, within density rel*sqrt(m), note) at v, log-log between the points."""
        vs = sorted({round(r.velocity_m_s, 12) for r in rows})
        mean_f = [float(np.mean([r.force_n for r in rows
                                 if math.isclose(r.velocity_m_s, u, rel_tol=1e-3)])) for u in vs]
        dens = [float(np.sqrt(np.mean([(r.force_stderr / r.force_n) ** 2
                                       * max(r.window_end_m - r.window_start_m, 1e-9)
                                       for r in rows if math.isclose(r.velocity_m_s, u,
                                                                     rel_tol=1e-3)])))
                for u in vs]
        lv, lf, ld = np.log(vs), np.log(mean_f), np.log(dens)
        note = ""
        if len(vs) == 1:
            return mean_f[0], dens[0], "one velocity measured: taken as flat"
        if not vs[0] * 0.999 <= v <= vs[-1] * 1.001:
            note = (f"V = {format_velocity(v)} outside the measured "
                    f"{format_velocity(vs[0])} .. {format_velocity(vs[-1])}: extrapolated")
        x = math.log(v)
        i = int(np.clip(np.searchsorted(lv, x) - 1, 0, len(vs) - 2))
        t = (x - lv[i]) / (lv[i + 1] - lv[i])
        return (float(np.exp(lf[i] + t * (lf[i + 1] - lf[i]))),
                float(np.exp(ld[i] + t * (ld[i + 1] - ld[i]))), note)

    def pull(spec: PullSpec) -> PullModel:
        rows = by.get((spec.series, spec.vibration))
        if not rows:
            have = ", ".join(f"{s} at {v}" for s, v in sorted(by))
            raise PlanError(f"--from: the run files have no steady {spec.series} pull at "
                            f"vibration {spec.vibration} (they have: {have}); plan with "
                            "--sim, or give runs that measured it")
        force, dens, note = curve(rows, spec.velocity_m_s)
        scale = bead_scale if spec.intruder == "bead" else WIRE_SCALE_M
        start = float(np.median([r.window_start_m for r in rows]))
        length = spec.distance_m - start
        steady = spec.distance_m >= start + MIN_LENGTH * scale
        phi = float(np.nanmean([r.phi for r in rows])) if any(
            math.isfinite(r.phi) for r in rows) else cell.phi
        corr = float(np.median([(r.window_end_m - r.window_start_m) / r.force_n_eff
                                for r in rows if r.force_n_eff > 0] or [math.nan]))
        amp = over.get(spec.series, 0.0)
        return PullModel(
            force_n=force, phi=phi, pressure_pa=pressure(cell, phi=phi),
            run_scatter=scatter, within=dens / math.sqrt(max(length, 1e-6)),
            bias=_leftover([(amp, scale)], start, spec.distance_m) if steady else 0.0,
            overshoot=amp, window_start_m=start, window_m=max(length, 0.0),
            corr_length_m=corr, steady=steady,
            note=note if steady else f"record too short: {spec.distance_m * 1e3:.3g} mm "
            f"against the {(start + MIN_LENGTH * scale) * 1e3:.3g} mm the window rule needs")

    names = ", ".join(str(p) for p in paths)
    sources = {
        "run_scatter": f"repeats of {len(pts)} points ({int(dof)} degrees of freedom), "
                       "less the pulls' own errors",
        "curve": f"measured points of {len(by)} curve(s), interpolated log-log in V",
        "curve:src": names,
        "overshoot": ", ".join(f"{s} {a * 100:+.1f} %" for s, a in sorted(over.items())),
        "overshoot:src": "peak of the stored force traces over the steady mean; relaxes "
                         "over the window rule's scale (assumed)",
        "within-pull noise": "each pull's stated (blocking) error, scaled as "
                             "1/sqrt(window length)",
        "within-pull noise:src": names,
        "levels": ", ".join(levels),
        "levels:src": "only the measured levels can be forecast",
    }
    return MeasurementModel(origin=f"run files: {names}", run_scatter=scatter,
                            wire_scale_m=WIRE_SCALE_M, bead_scale_m=bead_scale, cell=cell,
                            sources=sources, pull=pull, levels_known=levels)
