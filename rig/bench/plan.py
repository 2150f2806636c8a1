"""The campaign work-precision benchmark: rig time against the error of V* and beta, for
a protocol and for the protocol ``rig plan --target`` proposes for the same errors.

``python -m rig.bench plan [--protocol protocols/paper-wire.yaml] [-n 20] [--seed0 0]
[--workers 2] [--draws 200] [--plan-seed 0] [--throughput-n 8] [--quick] [--out DIR]``

1. The protocol as written: rig time (``rig validate``'s estimate) and ``rig plan``'s
   forecast 1-sigma errors of V* (wire, top level) and beta (wire, 0 %, all velocities).
2. ``rig plan --target`` for those same errors (``--target`` overrides): the proposal,
   written as ``DIR/<name>-proposed.yaml``, with its rig time and forecast.
3. Each protocol run as a simulated ensemble (`rig.ensemble`: ``-n`` campaigns, seeds
   ``--seed0`` + i, on ``--workers``): the sd of V* and beta over the campaigns (the
   actual 1-sigma error; its own relative uncertainty about 1 / sqrt(2 (n - 1))), the
   bias against the simulator's truth (and against the estimand, the report's fit on
   noise-free means), and whether the forecast is within 25 % of the sd.
4. Throughput: the same small ensemble (``demo -n --throughput-n``) on 1 worker, then
   on 2: the ratio of wall times (goal 1.8x) and campaigns per core-hour.

Writes ``DIR/plan-bench.json`` and ``DIR/plan-bench.png`` (rig time against error, both
protocols, forecast and measured), prints a table. Goals (issue 13 item 4): the
proposal reaches the same V* and beta errors in at most half the rig time; the
forecast within 25 % of the ensemble's sd; 2 workers at least 1.8x faster than 1.
Timing goals live here, never in tests. ``--quick``: the demo protocol, tiny ensembles
(a smoke test of the bench's logic, not a measurement).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

GOAL_TIME_FRACTION = 0.5
GOAL_FORECAST_RTOL = 0.25
GOAL_SPEEDUP = 1.8
ROOT = Path(__file__).resolve().parents[2]
V_STAR_KEY = "V* [wire {top}]"
BETA_KEY = "beta [wire 0 %, all velocities]"
BETA_FIT = "log mu = mu_eff(V0) + beta ln(V/V0), all velocities"


@dataclass(frozen=True)
class Quantity:
    """One quantity of the bench: how its table row and the fits are found."""

    name: str  # "V*", "beta"
    parameter: str  # the report's parameter
    relative: bool  # its error given relative (V*) or absolute (beta)


QUANTITIES = (Quantity("V*", "V*", True), Quantity("beta", "beta", False))


def _top_level(plan: Any) -> str:
    from rig.plan.design import design

    specs = [s for s in design(plan) if s.series == "wire"]
    return max(specs, key=lambda s: s.drive.value).vibration


def forecast_errors(fc: Any, top: str) -> dict[str, dict[str, float]]:
    """V* and beta of a `rig.plan.Forecast`: mean, sd, relative sd, stated error."""
    out = {}
    for q, key in zip(QUANTITIES, (V_STAR_KEY.format(top=top), BETA_KEY), strict=True):
        f = fc.get(key)
        out[q.name] = {"key": key, "mean": f.mean if f else math.nan,
                       "sd": f.sd if f else math.nan,
                       "relative": f.relative if f else math.nan,
                       "stated": f.stated if f else math.nan,
                       "sd_rel_se": f.sd_rel_se if f else math.nan,
                       "fitted": f.fitted if f else 0, "draws": fc.draws}
    return out


def _match(row: Any, q: Quantity, top: str) -> bool:
    from rig.report.fitting import LINEAR_FIT

    if q.name == "V*":
        return row.fit == LINEAR_FIT and row.parameter == "V*" and row.vibration == top
    return row.fit == BETA_FIT and row.parameter == "beta" and row.vibration == "0 %" \
        and row.series == "wire"


def measured_errors(rows: list[Any], top: str, n: int) -> dict[str, dict[str, float]]:
    """V* and beta of an ensemble's summary rows (`rig.ensemble.summary.QuantityRow`)."""
    out = {}
    for q in QUANTITIES:
        r = next((r for r in rows if _match(r, q, top)), None)
        if r is None:
            out[q.name] = {"n": 0, "n_missing": n}
            continue
        rmse = math.hypot(r.sd, r.bias) if math.isfinite(r.bias) else math.nan
        out[q.name] = {
            "n": r.n, "n_missing": r.n_missing, "mean": r.mean, "sd": r.sd,
            "relative": r.sd / abs(r.mean) if r.mean else math.nan,
            "sd_uncertainty": 1.0 / math.sqrt(2 * (r.n - 1)) if r.n > 1 else math.nan,
            "truth": r.truth, "truth_kind": r.truth_kind, "bias": r.bias,
            "bias_stderr": r.bias_stderr, "bias_estimand": r.bias_estimand,
            "estimand": r.estimand, "rms_error": rmse, "mean_stated": r.mean_stderr,
            "coverage": r.coverage, "coverage_err": r.coverage_err}
    return out


def within(forecast_sd: float, measured_sd: float, rtol: float = GOAL_FORECAST_RTOL) -> bool:
    """Whether the forecast error is within ``rtol`` of the measured sd."""
    return (math.isfinite(forecast_sd) and math.isfinite(measured_sd) and measured_sd > 0
            and abs(forecast_sd / measured_sd - 1.0) <= rtol)


def round_up_3(x: float) -> str:
    """``x`` to 3 significant digits, rounded up: the protocol meets its own target."""
    if not (math.isfinite(x) and x > 0):
        return f"{x:.3g}"
    step = 10.0 ** (math.floor(math.log10(x)) - 2)
    return f"{math.ceil(x / step - 1e-9) * step:.3g}"


def targets_for(fc: dict[str, dict[str, float]], top: str) -> list[str]:
    """``--target`` texts asking for the protocol's own forecast V* and beta errors
    (rounded up: rounded to the nearest, the protocol could miss its own target and the
    search then propose something dearer)."""
    return [f"V* [{top}]: {round_up_3(fc['V*']['relative'] * 100)} %",
            f"beta [0 %, all velocities]: {round_up_3(fc['beta']['sd'])}"]


def _ensemble(protocol: Path, out: Path, n: int, seed0: int, workers: int,
              say: Any, scheduler: str | None = None
              ) -> tuple[list[Any], Any, list[dict[str, Any]]]:
    import hashlib
    import shutil

    from rig.ensemble.results import existing
    from rig.ensemble.runner import run_ensemble
    from rig.ensemble.spec import Ensemble, Variant
    from rig.ensemble.summary import summarize

    # results already there are reused (run_ensemble's resume) only for the same text
    stamp = hashlib.sha256(protocol.read_bytes()).hexdigest()
    mark = out / "protocol.sha256"
    if out.exists() and (not mark.exists() or mark.read_text().strip() != stamp):
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    mark.write_text(stamp + "\n")
    ens = Ensemble(protocol=protocol, variants=[Variant("default")], n=n, seed0=seed0)
    run = run_ensemble(ens, out, workers=workers, scheduler=scheduler, say=say)
    mine = {c.key for c in ens.campaigns}
    results = [r for r in existing(out).values() if r["key"] in mine]
    return summarize(results), run, results


def throughput(protocol: Path, out: Path, n: int, seed0: int, say: Any) -> dict[str, Any]:
    """The same small ensemble on 1 worker, then on 2, each on a local cluster of its own
    (fresh output each; the wall time is the command's, the cluster's start included)."""
    import shutil

    res: dict[str, Any] = {"protocol": str(protocol), "n": n, "seed0": seed0}
    for w in (1, 2):
        d = out / f"throughput-{w}"
        shutil.rmtree(d, ignore_errors=True)
        _, run, results = _ensemble(protocol, d, n, seed0, w, say)
        done = [r for r in results if r.get("status") == "done"]
        res[f"workers_{w}"] = {
            "wall_s": run.wall_s, "ran": run.ran, "done": len(done),
            "campaigns_per_core_hour": run.per_core_hour,
            "campaign_wall_s_mean": (sum(r["wall_s"] for r in done) / len(done)
                                     if done else math.nan),
            "load_average": os.getloadavg()}
    res["speedup"] = res["workers_1"]["wall_s"] / res["workers_2"]["wall_s"]
    res["goal_speedup"] = GOAL_SPEEDUP
    res["met"] = res["speedup"] >= GOAL_SPEEDUP
    return res


def run_bench(args: argparse.Namespace, say: Any = print) -> dict[str, Any]:
    from rig.plan import forecast, sim_model
    from rig.plan.output import proposal_text
    from rig.plan.search import ALLOWED, search
    from rig.plan.target import parse_target
    from rig.protocol.load import load_protocol
    from rig.protocol.rigload import sim_rig_config

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    rig = sim_rig_config()
    model = sim_model()
    plan = load_protocol(args.protocol, rig=rig)
    top = _top_level(plan)
    t0 = time.perf_counter()
    base_fc = forecast(plan, model, draws=args.draws, seed=args.plan_seed)
    base = forecast_errors(base_fc, top)
    missing = [k for k, v in base.items() if not v["fitted"] >= 0.95 * v["draws"]]
    if missing and not args.target:
        raise SystemExit(f"rig.bench plan: {args.protocol}: the report does not fit "
                         f"{' and '.join(base[k]['key'] for k in missing)} in 95 % of "
                         "rig plan's draws: no error to compare")
    texts = args.target or targets_for(base, top)
    targets = [parse_target(t) for t in texts]
    say(f"rig plan --target {' --target '.join(repr(t) for t in texts)}")
    t1 = time.perf_counter()
    s = search(plan, model, targets, rig, draws=args.draws, seed=args.plan_seed,
               max_repeats=args.max_repeats, progress=lambda m: say(f"  plan: {m}"))
    search_s = time.perf_counter() - t1
    protocols: dict[str, dict[str, Any]] = {
        "as written": {"protocol": str(args.protocol), "rig_time_h": plan.estimated_s / 3600,
                       "forecast": base}}
    if s.best is not None:
        dest = out / f"{plan.name}-proposed.yaml"
        dest.write_text(proposal_text(plan, s, s.checks, model, dest, ALLOWED,
                                      plan.estimated_s / 3600), encoding="utf-8")
        prop = load_protocol(dest, rig=rig)
        protocols["proposed"] = {
            "protocol": str(dest), "rig_time_h": prop.estimated_s / 3600,
            "variant": s.best.variant.describe(),
            "forecast": forecast_errors(forecast(prop, model, draws=args.draws,
                                                 seed=args.plan_seed), top),
            "given_up": list(s.given_up)}
    else:
        say("rig plan: no allowed protocol reaches the targets; only the protocol as "
            "written is measured")
    with _cluster(args.workers) as address:  # one local cluster for both ensembles
        _accuracy(protocols, args, top, address, say)
    result: dict[str, Any] = {
        "when": time.strftime("%Y-%m-%d %H:%M"), "host": platform.node(),
        "python": platform.python_version(),
        "command": args.command_line, "targets": texts, "draws": args.draws,
        "plan_seed": args.plan_seed, "plan_search_s": search_s,
        "plan_forecast_s": t1 - t0, "protocols": protocols}
    if "proposed" in protocols:
        a, b = protocols["as written"], protocols["proposed"]
        frac = b["rig_time_h"] / a["rig_time_h"]
        same = {q.name: _no_worse(b["measured"][q.name], a["measured"][q.name])
                for q in QUANTITIES}
        result["goal"] = {"time_fraction": frac, "goal_fraction": GOAL_TIME_FRACTION,
                          "half_time_met": frac <= GOAL_TIME_FRACTION,
                          "measured_errors_no_worse": same}
    if args.throughput_n > 0:
        say(f"throughput: {args.throughput_protocol} -n {args.throughput_n} on 1 worker, "
            "then on 2")
        result["throughput"] = throughput(args.throughput_protocol, out, args.throughput_n,
                                          args.seed0, lambda m: say(f"  {m}"))
    return result


@contextlib.contextmanager
def _cluster(workers: int) -> Iterator[str]:
    """A LocalCluster as `rig.ensemble.cluster` starts one, its scheduler's address."""
    import logging

    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.worker.daemon": False}), \
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                         dashboard_address=None, silence_logs=logging.ERROR,
                         scheduler_kwargs={"host": "127.0.0.1"}, host="127.0.0.1") as c:
        yield c.scheduler_address


def _accuracy(protocols: dict[str, dict[str, Any]], args: argparse.Namespace, top: str,
              address: str, say: Any) -> None:
    """Each protocol's ensemble on the cluster at ``address``: what it measures."""
    for name, p in protocols.items():
        say(f"ensemble of {name}: {p['protocol']}, n = {args.n}, seeds {args.seed0} .. "
            f"{args.seed0 + args.n - 1}, {args.workers} workers")
        rows, run, results = _ensemble(Path(p["protocol"]),
                                       args.out / f"ensemble-{name.replace(' ', '-')}",
                                       args.n, args.seed0, args.workers,
                                       lambda m: say(f"  {m}"), scheduler=address)
        done = [r for r in results if r.get("status") == "done"]
        p["measured"] = measured_errors(rows, top, args.n)
        p["ensemble"] = {"n": args.n, "seed0": args.seed0, "workers": args.workers,
                         "done": len(done), "wall_s": run.wall_s,
                         "campaigns_per_core_hour": run.per_core_hour,
                         "rig_time_h_mean": (sum(r["rig_time_s"] for r in done) / len(done)
                                             / 3600 if done else math.nan)}
        p["forecast_within_25pct"] = {
            q.name: within(p["forecast"][q.name]["sd"],
                           p["measured"][q.name].get("sd", math.nan))
            for q in QUANTITIES}


def _no_worse(b: dict[str, float], a: dict[str, float]) -> bool | None:
    """The proposal's measured sd no more than the protocol's, within the two sds' own
    statistical uncertainty (None when either is missing)."""
    sa, sb = a.get("sd", math.nan), b.get("sd", math.nan)
    if not (math.isfinite(sa) and math.isfinite(sb)):
        return None
    u = math.hypot(a.get("sd_uncertainty", 0.0), b.get("sd_uncertainty", 0.0))
    return sb <= sa * (1.0 + u)


def _err_text(q: Quantity, d: dict[str, float]) -> str:
    sd = d.get("sd", math.nan)
    if not math.isfinite(sd):
        return "not fitted"
    if q.relative:
        return f"{d['relative'] * 100:.2f} %"
    return f"{sd:.4f}"


def table(result: dict[str, Any]) -> list[str]:
    lines = [f"{'protocol':<11} {'rig time':>9} {'quantity':<5} {'forecast':>9} "
             f"{'measured sd':>12} {'+-':>5} {'bias':>10} {'rms error':>10} "
             f"{'bias (est.)':>11} {'stated':>9} {'cover.':>7} {'within 25 %':>11}"]
    for name, p in result["protocols"].items():
        for q in QUANTITIES:
            f, m = p["forecast"][q.name], p.get("measured", {}).get(q.name, {})
            bias, rmse, best, stated = (m.get(k, math.nan) for k in (
                "bias", "rms_error", "bias_estimand", "mean_stated"))
            if q.relative and m.get("mean"):
                bias, rmse, best, stated = (x / abs(m["mean"])
                                            for x in (bias, rmse, best, stated))
            fmt = (lambda x: f"{x * 100:.2f} %") if q.relative else (lambda x: f"{x:.4f}")
            cov = m.get("coverage", math.nan)
            lines.append(
                f"{name:<11} {p['rig_time_h']:>7.1f} h {q.name:<5} {_err_text(q, f):>9} "
                f"{_err_text(q, m):>12} "
                + (f"{m['sd_uncertainty'] * 100:>4.0f}%" if "sd_uncertainty" in m
                   and math.isfinite(m["sd_uncertainty"]) else f"{'-':>5}")
                + f" {fmt(bias) if math.isfinite(bias) else '-':>10} "
                f"{fmt(rmse) if math.isfinite(rmse) else '-':>10} "
                f"{fmt(best) if math.isfinite(best) else '-':>11} "
                f"{fmt(stated) if math.isfinite(stated) else '-':>9} "
                f"{f'{cov * 100:.0f} %' if math.isfinite(cov) else '-':>7} "
                f"{'yes' if p.get('forecast_within_25pct', {}).get(q.name) else 'no':>11}")
    g = result.get("goal")
    if g:
        lines.append(f"proposal / protocol rig time: {g['time_fraction']:.2f} (goal <= "
                     f"{g['goal_fraction']:.2f}: {'met' if g['half_time_met'] else 'NOT met'})"
                     "; measured errors no worse: "
                     + ", ".join(f"{k} {'yes' if v else 'no' if v is not None else '-'}"
                                 for k, v in g["measured_errors_no_worse"].items()))
    t = result.get("throughput")
    if t:
        lines.append(f"throughput ({Path(t['protocol']).stem} -n {t['n']}): 1 worker "
                     f"{t['workers_1']['wall_s']:.1f} s, "
                     f"2 workers {t['workers_2']['wall_s']:.1f} s: {t['speedup']:.2f}x (goal "
                     f">= {t['goal_speedup']:g}x: {'met' if t['met'] else 'NOT met'}); "
                     f"{t['workers_1']['campaigns_per_core_hour']:.0f} and "
                     f"{t['workers_2']['campaigns_per_core_hour']:.0f} campaigns per "
                     "core-hour")
    return lines


def write_figure(result: dict[str, Any], path: Path) -> Path:
    """Rig time against error, V* and beta panels: forecast (open) and measured sd
    (filled, with the sd's statistical uncertainty) and rms error (cross) per protocol."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11.5, 4.2), layout="constrained")
    colours = {"as written": "tab:blue", "proposed": "tab:orange"}
    for ax, q in zip(axes, QUANTITIES, strict=True):
        for name, p in result["protocols"].items():
            c, t = colours.get(name, "k"), p["rig_time_h"]
            f = p["forecast"][q.name]
            m = p.get("measured", {}).get(q.name, {})
            scale = 100.0 if q.relative else 1.0
            fy = (f["relative"] if q.relative else f["sd"]) * scale
            ax.plot([t], [fy], "o", mfc="none", mec=c, ms=10,
                    label=f"{name}: forecast (rig plan)")
            if math.isfinite(m.get("sd", math.nan)):
                my = (m["relative"] if q.relative else m["sd"]) * scale
                ax.errorbar([t], [my], yerr=[my * m["sd_uncertainty"]], fmt="o", color=c,
                            capsize=4, label=f"{name}: measured sd (n = {m['n']})")
                if math.isfinite(m.get("rms_error", math.nan)):
                    ry = m["rms_error"] / (abs(m["mean"]) if q.relative else 1.0) * scale
                    ax.plot([t], [ry], "x", color=c, ms=9,
                            label=f"{name}: measured rms error against the truth")
        ax.set_xlabel("rig time (h, rig validate's estimate)")
        ax.set_ylabel(f"1-sigma error of {q.name} " + ("(%)" if q.relative
                                                       else "(dimensionless)"))
        ax.set_title("V* (wire, top level)" if q.name == "V*" else
                     "beta (wire, 0 %, all velocities)", fontsize=10)
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m rig.bench plan", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--protocol", type=Path, default=ROOT / "protocols" / "paper-wire.yaml")
    p.add_argument("-n", type=int, default=20, help="campaigns per ensemble (default 20)")
    p.add_argument("--seed0", type=int, default=0,
                   help="campaign i has sim seed seed0 + i (default 0)")
    p.add_argument("--workers", type=int, default=2, help="dask workers (default 2)")
    p.add_argument("--draws", type=int, default=200, help="rig plan's draws (default 200)")
    p.add_argument("--plan-seed", type=int, default=0, help="rig plan's seed (default 0)")
    p.add_argument("--max-repeats", type=int, default=12)
    p.add_argument("--target", action="append", default=[],
                   help="instead of the protocol's own forecast V* and beta errors")
    p.add_argument("--throughput-n", type=int, default=8,
                   help="campaigns per throughput ensemble; 0: skip (default 8)")
    p.add_argument("--throughput-protocol", type=Path,
                   default=ROOT / "protocols" / "demo.yaml",
                   help="the throughput ensembles' protocol (default: demo)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke test: the demo protocol, n 2, 20 draws, 1 worker, "
                        "throughput n 2")
    p.add_argument("--out", type=Path, default=Path("bench-plan"))
    return p


def main(argv: list[str] | None = None) -> int:
    import sys

    args = parser().parse_args(argv)
    args.command_line = "python -m rig.bench plan " + " ".join(
        sys.argv[1:] if argv is None else argv)
    if args.quick:
        if args.protocol == parser().get_default("protocol"):
            args.protocol = ROOT / "protocols" / "demo.yaml"
        args.n, args.draws, args.workers = 2, 20, 1
        args.max_repeats = min(args.max_repeats, 4)
        args.throughput_n = min(args.throughput_n, 2)
    result = run_bench(args)
    path = args.out / "plan-bench.json"
    path.write_text(json.dumps(result, indent=1, default=_json) + "\n", encoding="utf-8")
    print("\n".join(table(result)))
    print(path)
    print(write_figure(result, args.out / "plan-bench.png"))
    return 0


def _json(x: Any) -> Any:
    if isinstance(x, Path):
        return str(x)
    raise TypeError(type(x))
