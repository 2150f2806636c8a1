"""One simulated campaign, as a dask task: ``rig run --sim`` then the report's fits.

`run_campaign` does what `rig run PROTOCOL --sim --sim-seed A --seed B [--sim-config F]`
does (`rig.cli.run`: the plan validated against the simulated rig, the simulated rig
started in this process, `rig.engine.session.run_plan` with its stand-ins for the
operator's hands), without the terminal's parts (signal handlers, which only the main
thread may set, the progress display, RUN.log), then what `rig report` computes
(`rig.report.runs.load_campaign`, `rig.report.tables.points`, `rig.report.fitting.fits`),
and adds the simulator's truth (`rig.ensemble.truth`). It returns a result dict (JSON-ready: NaN as
None); an exception is returned as a ``failed`` result with its message, never raised,
so one bad campaign does not stop the ensemble.

Test hooks (``task["hooks"]``, set by tests through the ``SONORIG_ENSEMBLE_HOOKS``
environment variable of the client): ``crash_once: {key, marker}`` ends the worker
process (``os._exit``) the first time campaign ``key`` runs, noting it in ``marker``;
``fail: [key, ...]`` raises in those campaigns.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import shutil
import socket
import time
import traceback
from dataclasses import asdict
from pathlib import Path
from typing import Any

#: The fields of `rig.report.tables.FitRow` a result holds per fitted quantity (SI).
FIT_FIELDS = ("fit", "series", "vibration", "velocity_m_s", "parameter", "value", "stderr",
              "unit", "n", "reduced_chi2", "p_value", "note")


def clean(value: Any) -> Any:
    """JSON-ready: NaN and infinities as None, tuples as lists, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    return value


def _hooks(task: dict[str, Any]) -> None:
    hooks = task.get("hooks") or {}
    crash = hooks.get("crash_once")
    if crash and crash.get("key") == task["key"]:
        marker = Path(crash["marker"])
        if not marker.exists():
            marker.write_text(f"{task['key']} pid {os.getpid()}\n", encoding="utf-8")
            os._exit(17)  # the worker process is lost mid-campaign
    if task["key"] in (hooks.get("fail") or []):
        raise RuntimeError(f"test hook: campaign {task['key']} fails on purpose")


def run_campaign(task: dict[str, Any]) -> dict[str, Any]:
    """Run one campaign (see the module doc); ``task`` from `rig.ensemble.cluster.task`."""
    t0, c0 = time.perf_counter(), time.process_time()
    result: dict[str, Any] = {k: task[k] for k in ("key", "variant", "index", "sim_seed",
                                                   "order_seed", "command", "protocol",
                                                   "sim_config", "texts")
              if k in task}
    result.update(worker=f"{socket.gethostname()}:{os.getpid()}", started=time.time())
    work = Path(task["work"])
    log = io.StringIO()
    try:
        _hooks(task)
        shutil.rmtree(work, ignore_errors=True)  # what a lost attempt left
        work.mkdir(parents=True)
        with contextlib.redirect_stdout(log):
            result.update(_run(task, work))
    except Exception as exc:
        result.update(status="failed", message=f"{type(exc).__name__}: {exc}",
                      traceback="".join(traceback.format_exception(exc))[-4000:])
    finally:
        if not task.get("keep_runs"):
            shutil.rmtree(work, ignore_errors=True)
    result.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0,
                  log=log.getvalue()[-2000:])
    return clean(result)


def _run(task: dict[str, Any], work: Path) -> dict[str, Any]:
    from rig.engine.session import new_run_paths, run_plan
    from rig.protocol import load_protocol
    from rig.protocol.rigload import SIM_RIG, sim_rig_config
    from rig.report.runs import load_campaign
    from rig.report.tables import points
    from rig.simulated import SimHooks, load_sim_config, simulated_rig
    from rig.storage.schema import Entry

    sim_config = Path(task["sim_config"]) if task["sim_config"] else None
    rig_validation = sim_rig_config()
    plan = load_protocol(Path(task["protocol"]), seed=task["order_seed"], rig=rig_validation)
    sim = load_sim_config(sim_config)
    paths = new_run_paths(work, plan.name)
    with simulated_rig(task["sim_seed"], sim_config, rig_config=SIM_RIG) as (rig_sim, rig_cfg):
        hooks = SimHooks(rig_sim)
        outcome = run_plan(plan, rig_cfg, paths, operator=hooks.operator, mount=hooks.mount,
                           restore_world=hooks.restore_world,
                           extra={Entry.SIM: True, Entry.SIM_SEED: task["sim_seed"],
                                  Entry.SIM_CONFIG: str(sim_config.resolve())
                                  if sim_config else ""})
        rig_time = float(rig_sim.clock.now())
    t_report = time.perf_counter()
    campaign = load_campaign([paths.run_file])
    pts = points(campaign)
    out_rows = fit_rows(pts, sim, rig_validation)
    return {
        "status": "done" if outcome.status == "done" else outcome.status,
        "message": outcome.reason,
        "counts": dict(outcome.counts),
        "rig_time_s": rig_time,
        "report_wall_s": time.perf_counter() - t_report,
        "n_pulls": len(campaign.pulls),
        "points": [asdict(p) for p in pts],
        "fits": out_rows,
        "physics": {"linear_velocity": sim.packing.linear_velocity,
                    "gamma_max": sim.packing.gamma_max,
                    "wire_beta": sim.packing.wire_beta,
                    "run_scatter": sim.packing.run_scatter},
    }


def fit_rows(pts: list[Any], sim: Any, rig_validation: Any) -> list[dict[str, Any]]:
    """The report's fits of a campaign's points, each row with the simulator's truth (its
    closed form, else the same fit on the model's noise-free means) and the estimand."""
    from rig.ensemble.truth import ESTIMAND, MODEL, TruthModel, closed_form, estimands, row_key
    from rig.report.fitting import LEFT_OUT, fits

    rows = [r for r in fits(pts) if r.fit != LEFT_OUT]
    gen = rig_validation.generator
    model = TruthModel(sim, float(gen.max_drive_vpp), float(gen.frequency))
    estimand = estimands(pts, model)
    out_rows = []
    for r in rows:
        d = {k: getattr(r, k) for k in FIT_FIELDS}
        closed = closed_form(r, model, pts)
        est = estimand.get(row_key(r), math.nan)
        if closed is not None:
            d.update(truth=closed[0], truth_kind=MODEL, truth_definition=closed[1])
        elif math.isfinite(est):
            d.update(truth=est, truth_kind=ESTIMAND,
                     truth_definition="the report's fit on the model's noise-free means")
        else:
            d.update(truth=math.nan, truth_kind="", truth_definition="")
        d["estimand"] = est
        out_rows.append(d)
    return out_rows


def refit(result: dict[str, Any], sims: dict[Any, Any] | None = None) -> dict[str, Any]:
    """``result`` with its fits made again from its stored points by the report's current
    fits (and the truth again): what a change of the fit rules gives on the same
    campaigns, without running them again. The points (windows, steadiness, means) stay
    as the campaign's report made them. A result that did not finish is returned as is."""
    from rig.protocol.rigload import sim_rig_config
    from rig.report.tables import Point
    from rig.simulated import load_sim_config

    if result.get("status") != "done" or not result.get("points"):
        return result
    pts = [Point(**{k: (math.nan if v is None else v) for k, v in p.items()})
           for p in result["points"]]
    key = result.get("sim_config")
    cache = {} if sims is None else sims  # ``sims``: the parsed configs, shared by calls
    if key not in cache:
        cache[key] = (load_sim_config(Path(key) if key else None), sim_rig_config())
    sim, rig = cache[key]
    return clean({**result, "fits": fit_rows(pts, sim, rig), "refitted": True})
