"""What ``rig plan`` prints and writes: the model's parameters, the forecast, the
variations table (stdout and plan.csv), plan.png, and the proposed protocol's YAML."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

from rig.plan.design import PullSpec, Variant, dump, relocated, variant_data
from rig.plan.forecast import Forecast, Quantity
from rig.plan.levels import ends_split, splits
from rig.plan.model import MeasurementModel
from rig.plan.search import Search
from rig.plan.target import Check
from rig.plan.variations import Row
from rig.vocabulary.plan import Plan
from rig.vocabulary.values import format_velocity


def value_text(q: Quantity, x: float) -> str:
    if not math.isfinite(x):
        return "-"
    if q.unit == "m/s":
        return f"{x * 1e3:.4g} mm/s"
    return f"{x:.4g}" + (f" {q.unit}" if q.unit else "")


def model_lines(model: MeasurementModel) -> list[str]:
    lines = ["measurement model"]
    for name, value, src in model.parameters():
        lines.append(f"  {name:<20} {value}" + (f"   [{src}]" if src else ""))
    return lines


def pull_lines(specs: Sequence[PullSpec], model: MeasurementModel) -> list[str]:
    """One line per pull kind of the design: what the model says one pull yields."""
    lines = [f"  {'pull kind':<34} {'force':>10} {'scatter':>8} {'within':>8} {'overshoot':>9}"
             f" {'leftover':>9} {'window':>16} {'corr.':>8}  steady"]
    for s in sorted(specs, key=lambda s: (s.series, s.vibration, s.velocity_m_s)):
        pm = model.pull(s)
        kind = f"{s.series} {s.vibration} {format_velocity(s.velocity_m_s)} x{s.repeats}"
        window = (f"{pm.window_start_m * 1e3:.2g}+{pm.window_m * 1e3:.3g} mm"
                  if math.isfinite(pm.window_start_m) else "-")
        corr = f"{pm.corr_length_m * 1e6:.3g} um" if math.isfinite(pm.corr_length_m) else "-"
        lines.append(f"  {kind:<34} {pm.force_n * 1e3:>7.4g} mN {pm.run_scatter * 100:>7.2f}%"
                     f" {pm.within * 100:>7.3f}% {pm.overshoot * 100:>8.1f}%"
                     f" {pm.bias * 100:>8.3f}% {window:>16} {corr:>8}  "
                     + ("yes" if pm.steady else f"NO ({pm.note})"))
    return lines


def forecast_lines(fc: Forecast) -> list[str]:
    lines = [f"forecast ({fc.draws} synthetic campaigns, seed {fc.seed}, through "
             "rig.report.fitting.fits; MC: the 1-sigma error's own uncertainty from the "
             "draws)",
             f"  {'quantity':<44} {'mean':>14} {'1-sigma error':>14} {'rel.':>7} "
             f"{'MC':>6} {'stated':>14}  fitted"]
    for q in fc.quantities:
        rel = f"{q.relative * 100:.2f}%" if math.isfinite(q.relative) else "-"
        mc = f"±{q.sd_rel_se * 100:.2g}%" if math.isfinite(q.sd_rel_se) else "-"
        lines.append(f"  {q.key:<44} {value_text(q, q.mean):>14} {value_text(q, q.sd):>14} "
                     f"{rel:>7} {mc:>6} {value_text(q, q.stated):>14}  {q.fitted}/{q.draws}")
        if q.fitted < q.draws:
            lines.append(f"      {q.note}")
    return lines


def headline(rows: Sequence[Row]) -> list[str]:
    """The quantities shown in the variations table: V* and the first beta, then the
    rest of the protocol's in CSV only."""
    base = rows[0].forecast
    if base is None:
        return []
    keys = [q.key for q in base.quantities]
    pick = [k for k in keys if k.startswith("V* [")][:1]
    pick += [k for k in keys if k.startswith("beta [")][:1]
    pick += [k for k in keys if k.startswith(("slope b", "exponent p", "drive fraction"))][:2]
    return pick or keys[:2]


def _err(fc: Forecast | None, key: str) -> tuple[float, float]:
    q = fc.get(key) if fc is not None else None
    if q is None or q.fitted < 0.95 * q.draws:
        return math.nan, math.nan
    return q.sd, q.relative


def variation_lines(rows: Sequence[Row]) -> list[str]:
    keys = headline(rows)
    head = f"  {'variation':<12} {'setting':<10} {'rig time':>10}"
    for k in keys:
        head += f" {k[:26]:>28}"
    lines = ["what changes it (one knob at a time; error: sd over the draws, relative in "
             "brackets)", head]
    for r in rows:
        line = f"  {r.family:<12} {r.setting:<10} " + (
            f"{r.rig_time_s / 3600:>8.1f} h" if math.isfinite(r.rig_time_s) else f"{'-':>10}")
        if r.problem:
            lines.append(line + f"  invalid: {r.problem}")
            continue
        for k in keys:
            sd, rel = _err(r.forecast, k)
            q = r.forecast.get(k) if r.forecast else None
            cell = "not fitted" if q is None or not math.isfinite(sd) else (
                f"{value_text(q, sd)} ({rel * 100:.2f}%)" if q.unit else f"{sd:.3g}")
            line += f" {cell:>28}"
        lines.append(line)
    return lines


def write_csv(path: Path, rows: Sequence[Row]) -> Path:
    """plan.csv: one row per (variation, quantity), SI units named in the header."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["family", "setting", "variant", "rig_time_h", "quantity", "unit",
                    "mean", "error_1sigma", "error_relative", "stated_error_mean",
                    "fitted", "draws", "note"])
        for r in rows:
            hours = f"{r.rig_time_s / 3600:.4g}" if math.isfinite(r.rig_time_s) else ""
            if r.forecast is None:
                w.writerow([r.family, r.setting, r.variant.describe(), hours, "", "", "", "",
                            "", "", "", "", f"invalid: {r.problem}"])
                continue
            for q in r.forecast.quantities:
                w.writerow([r.family, r.setting, r.variant.describe(), hours, q.key,
                            q.unit or "1", f"{q.mean:.6g}", f"{q.sd:.6g}",
                            f"{q.relative:.6g}", f"{q.stated:.6g}", q.fitted, q.draws,
                            q.note])
    return path


def write_figure(path: Path, rows: Sequence[Row]) -> Path:
    """plan.png: rig time against the forecast error, one curve per variation family,
    one panel per headline quantity (V* and beta at least, when fitted)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = headline(rows) or ["(none)"]
    fig, axes = plt.subplots(1, len(keys), figsize=(5.2 * len(keys) + 1.6, 4.2),
                             squeeze=False, layout="constrained")
    base = rows[0]
    for ax, key in zip(axes[0], keys, strict=True):
        q0 = base.forecast.get(key) if base.forecast else None
        relative = q0 is not None and bool(q0.unit)
        for family in dict.fromkeys(r.family for r in rows[1:]):
            errs = [(r.rig_time_s / 3600, _err(r.forecast, key), r.setting) for r in rows
                    if r.family == family and r.forecast is not None]
            pts = [(t, e[1] * 100 if relative else e[0], s) for t, e, s in errs
                   if math.isfinite(e[0])]
            if not pts:
                continue
            pts.sort()
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=family)
            for t, e, s in pts:
                ax.annotate(s, (t, e), textcoords="offset points", xytext=(3, 3),
                            fontsize=7)
        e0 = _err(base.forecast, key)
        if math.isfinite(e0[0]):
            ax.plot([base.rig_time_s / 3600], [e0[1] * 100 if relative else e0[0]], "k*",
                    markersize=12, label="protocol as written")
        ax.set_xscale("log")
        ax.set_yscale("log")
        from matplotlib.ticker import ScalarFormatter

        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(ScalarFormatter())
        ax.set_xlabel("rig time (h)")
        ax.set_ylabel(f"forecast 1-sigma error of {key.split(' [')[0]} "
                      + ("(%)" if relative else "(dimensionless)"))
        ax.set_title(key, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:  # beside the panels, never over the data
        fig.legend(handles, labels, loc="outside right center", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def target_lines(s: Search) -> list[str]:
    lines = []
    if s.best is not None:
        lines.append(f"proposal: {s.best.variant.describe()}: {s.best.rig_time_s / 3600:.1f} h "
                     f"of rig time ({s.tried} forecasts in full, {s.skipped} screens with a "
                     "tenth of the draws)")
    else:
        lines.append(f"no allowed protocol reaches every target ({s.tried} candidates "
                     f"forecast); the best reachable, {s.largest.variant.describe()} "
                     f"({s.largest.rig_time_s / 3600:.1f} h):")
    for c in s.checks:
        lines.append(f"  {c.target.text!r}: {c.shown()} "
                     f"({'met' if c.met else 'NOT met'}{'; ' + c.key if c.key else ''})")
    if s.best is not None and s.given_up:
        lines.append("  fits of the protocol as written that the proposal no longer makes "
                     "(no target named them; --keep-fits keeps them): "
                     + "; ".join(s.given_up))
    return lines


def proposal_text(plan: Plan, s: Search, checks: Sequence[Check], model: MeasurementModel,
                  out: Path, allowed: Sequence[str], base_hours: float) -> str:
    """The proposed protocol's YAML, its rig: relative to ``out``, with a header."""
    assert s.best is not None
    v = s.best.variant
    data = relocated(variant_data(plan.text, str(plan.path), v), plan.path, out)
    buys = "; ".join(f"{c.target.text} -> {c.shown()}" for c in checks)
    steps = variant_data(plan.text, str(plan.path), Variant()).get("steps")
    apart = v.per_level is not None and isinstance(steps, list) and splits(steps,
                                                                           v.per_level)
    notes = []
    if apart:
        notes += ["  Each vibration level now has a sweep of its own (its repeats and",
                  "  velocities differ): the levels run one after the other, each in the",
                  "  sweep's order among itself, so a slow drift of the rig would follow the",
                  "  level."]
    for c in ends_split(v.per_level or ()):
        notes += [f"  Ends-weighted repeats at {c.level}: the slowest and the fastest of its",
                  f"  velocities are pulled {c.repeats} times, those between them "
                  f"{c.interior_repeats} time{'s' if c.interior_repeats != 1 else ''};",
                  "  the ends and the interior are sweeps of their own that run one after",
                  "  the other, each shuffled among itself (in the sweep's order), so a",
                  "  slow drift of the rig would follow them. The slope in ln V is",
                  "  measured at the ends; the interior's few pulls test the law's form",
                  "  only (the report fits 'all velocities' with 3 of them or more)."]
    if s.given_up:
        notes += ["  Fits the protocol as written makes that this one does not (no target",
                  "  named them): " + "; ".join(s.given_up) + "."]
    header = "\n".join([
        f"Proposed by `rig plan {plan.path} --target ...` from {plan.name}:",
        f"  {v.describe()}: {s.best.rig_time_s / 3600:.1f} h of rig time "
        f"(the protocol as written: {base_hours:.1f} h).",
        f"  Forecast errors (1 sigma, {s.best.forecast.draws if s.best.forecast else 0} "
        f"synthetic campaigns; in brackets each error's own uncertainty from the draws): "
        f"{buys}.",
        f"  Measurement model: {model.origin}.",
        f"  Changed only what the operator allowed: {', '.join(allowed)}.",
        "  Held fixed: the preparation and the tare of every unit, the vibration levels,",
        "  the sweeps' order and seed, the fault policies and interlocks, and everything",
        "  the model does not know (packing history, drift of the rig): those are",
        "  never optimised away.",
        *notes,
        "  Check it: rig validate THIS_FILE",
    ])
    return dump(data, header)
