"""An ensemble from start to summary: the campaigns not yet in the output run on dask,
each result written as it arrives, then ensemble.csv, ensemble.png, ensemble.json and
commands.txt.

Output directory (``--out``):

- ``results/<variant>-<i>.json``: one campaign (`rig.ensemble.results`);
- ``variants/<name>.yaml``: the simulated rig of a variant with ``--vary`` values;
- ``commands.txt``: per campaign, the `rig run` that re-runs it by hand;
- ``ensemble.csv``: the summary (`rig.ensemble.summary`); ``ensemble.png`` its figure;
- ``ensemble.json``: this invocation: what ran, on what cluster, wall and CPU time,
  campaigns per core-hour; ``work/``: the running campaigns' run files (removed after
  each, unless ``keep_runs``).
"""

from __future__ import annotations

import json
import math
import os
import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.ensemble.results import existing, write_result
from rig.ensemble.spec import CampaignSpec, Ensemble

HOOKS_ENV = "SONORIG_ENSEMBLE_HOOKS"  # test hooks, see rig.ensemble.campaign


@dataclass
class EnsembleRun:
    """What one invocation did."""

    total: int
    skipped: int
    ran: int = 0
    failed: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    campaign_cpu_s: float = 0.0
    campaign_wall_s: float = 0.0
    workers: int = 0
    cluster: str = ""
    files: list[Path] = field(default_factory=list)

    @property
    def per_core_hour(self) -> float:
        """Campaigns run per core-hour of the cluster (workers x wall time)."""
        if not self.ran or not self.workers or not self.wall_s:
            return math.nan
        return self.ran / (self.workers * self.wall_s / 3600.0)


def task(spec: CampaignSpec, ens: Ensemble, out: Path, *, keep_runs: bool,
         hooks: dict[str, Any], token: str,
         texts: dict[str, str | None] | None = None) -> dict[str, Any]:
    """The dict `rig.ensemble.campaign.run_campaign` runs (plain data, for pickling)."""
    return {"key": spec.key, "variant": spec.variant.name, "index": spec.index,
            "sim_seed": spec.sim_seed, "order_seed": spec.order_seed,
            "command": spec.command(ens.protocol),
            "protocol": str(ens.protocol.resolve()),
            "sim_config": str(spec.variant.path) if spec.variant.path else None,
            "texts": texts or _texts(ens.protocol, spec.variant.path),
            "work": str((out / "work" / spec.key).resolve()), "keep_runs": keep_runs,
            "hooks": hooks, "token": token}


def _texts(protocol: Path, sim_config: Path | None) -> dict[str, str | None]:
    """SHA-256 of the protocol's and the sim config's text, as a result records them."""
    import hashlib

    def digest(path: Path | None) -> str | None:
        return hashlib.sha256(path.read_bytes()).hexdigest() if path else None

    return {"protocol": digest(protocol), "sim config": digest(sim_config)}


def variant_texts(ens: Ensemble) -> dict[str, dict[str, str | None]]:
    """`_texts` of each variant of ``ens``, by variant name (each file read once)."""
    return {v.name: _texts(ens.protocol, v.path) for v in ens.variants}


def check_same_campaigns(ens: Ensemble, out: Path, have: dict[str, dict[str, Any]],
                         texts: dict[str, dict[str, str | None]] | None = None) -> None:
    """Refuse (`ConfigError`) when a result already in ``out`` has a campaign's key but was
    another campaign (other seeds, another protocol or sim config file): reusing it would
    report those campaigns as these ones (a key names the variant and the index only).
    Files are compared by the SHA-256 of their text (an edited protocol is another
    campaign), by name for results written before the texts were recorded, so that a
    checkout moved elsewhere still resumes."""
    from rig.errors import ConfigError

    def name(path: object) -> str | None:
        return Path(str(path)).name if path else None

    texts_now = texts if texts is not None else variant_texts(ens)

    for c in ens.campaigns:
        r = have.get(c.key)
        if r is None:
            continue
        wanted = {"sim seed": c.sim_seed, "order seed": c.order_seed,
                  "protocol": ens.protocol.name, "sim config": name(c.variant.path)}
        stored = {"sim seed": r.get("sim_seed"), "order seed": r.get("order_seed"),
                  "protocol": name(r.get("protocol")), "sim config": name(r.get("sim_config"))}
        was = r.get("texts")
        if isinstance(was, dict):
            now = texts_now[c.variant.name]
            for what in ("protocol", "sim config"):
                wanted[what], stored[what] = (
                    f"the text sha256 {now[what][:12]}" if now[what] else None,
                    f"the text sha256 {was[what][:12]}" if was.get(what) else None)
        for what, value in wanted.items():
            if stored[what] != value:
                raise ConfigError(
                    f"{out / 'results' / (c.key + '.json')}: campaign {c.key} there ran "
                    f"with {what} {stored[what]}, this ensemble asks {value}: it is "
                    "another campaign. Give another --out (or the same --seed0, protocol "
                    "and sim configs to resume that ensemble)")


def run_ensemble(ens: Ensemble, out: Path, *, scheduler: str | None = None,
                 workers: int | None = None, retries: int = 2, retry_failed: bool = False,
                 keep_runs: bool = False, refit: bool = False,
                 say: Callable[[str], None] = print) -> EnsembleRun:
    """Run the campaigns of ``ens`` not yet in ``out``, then summarize them all. With
    ``refit``, run none: fit every stored campaign's points again with the report's current
    fits (`rig.ensemble.campaign.refit`) and summarize those."""
    from rig.ensemble.cluster import run_tasks
    from rig.ensemble.figure import write_figure
    from rig.ensemble.summary import summarize, write_csv

    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    have = existing(out)
    texts = variant_texts(ens)
    check_same_campaigns(ens, out, have, texts)
    todo = [] if refit else [c for c in ens.campaigns if c.key not in have
                             or (retry_failed and have[c.key].get("status") != "done")]
    run = EnsembleRun(total=len(ens.campaigns), skipped=len(ens.campaigns) - len(todo))
    (out / "commands.txt").write_text(
        "".join(f"{c.key}: {c.command(ens.protocol)}\n" for c in ens.campaigns),
        encoding="utf-8")
    hooks = json.loads(os.environ.get(HOOKS_ENV) or "{}")
    if refit:
        from rig.ensemble.campaign import refit as refit_result

        sims: dict[Any, Any] = {}  # each sim config parsed once
        again = [refit_result(have[c.key], sims) for c in ens.campaigns if c.key in have]
        for r in again:
            write_result(out, r)
        say(f"refitted {sum(1 for r in again if r.get('refitted'))} of {run.total} "
            f"campaigns from their stored points ({run.total - len(again)} not in "
            f"{out / 'results'})")
    elif run.skipped:
        say(f"{run.skipped} of {run.total} campaigns already in {out / 'results'}: not run "
            "again")
    if todo:
        token = secrets.token_hex(4)
        tasks = [task(c, ens, out, keep_runs=keep_runs, hooks=hooks, token=token,
                      texts=texts[c.variant.name]) for c in todo]

        def on_result(result: dict[str, Any]) -> None:
            write_result(out, result)
            run.ran += 1
            run.campaign_cpu_s += result.get("cpu_s") or 0.0
            run.campaign_wall_s += result.get("wall_s") or 0.0
            status = result["status"]
            if status != "done":
                run.failed.append(result["key"])
            extra = (f"  {result.get('wall_s', 0):.1f} s wall, rig time "
                     f"{(result.get('rig_time_s') or 0) / 3600:.2f} h"
                     if status == "done" else f": {result.get('message', '')}")
            say(f"[{run.ran}/{len(todo)}] {result['key']} {status}{extra}")

        about = run_tasks(tasks, on_result, scheduler=scheduler, workers=workers,
                          retries=retries)
        run.workers, run.cluster = about["threads"] or about["workers"], about["cluster"]
    results = sorted(existing(out).values(), key=lambda r: (r["variant"], r["index"]))
    mine = {c.key for c in ens.campaigns}
    results = [r for r in results if r["key"] in mine]
    rows = summarize(results)
    run.files = [write_csv(out / "ensemble.csv", rows),
                 write_figure(out / "ensemble.png", rows, results)]
    run.wall_s = time.perf_counter() - t0
    stats = {
        "protocol": str(ens.protocol), "n": ens.n, "seed0": ens.seed0,
        "variants": [{"name": v.name, "sim_config": str(v.path) if v.path else None,
                      "base": str(v.base) if v.base else None,
                      "overrides": dict(v.overrides)} for v in ens.variants],
        "campaigns": run.total, "skipped": run.skipped, "ran": run.ran,
        "failed": run.failed, "done": sum(1 for r in results if r["status"] == "done"),
        "cluster": run.cluster, "workers": run.workers, "wall_s": run.wall_s,
        "campaign_wall_s": run.campaign_wall_s, "campaign_cpu_s": run.campaign_cpu_s,
        "campaigns_per_core_hour": None if math.isnan(run.per_core_hour)
        else run.per_core_hour,
    }
    path = out / "ensemble.json"
    path.write_text(json.dumps(stats, indent=1) + "\n", encoding="utf-8")
    run.files.append(path)
    return run
