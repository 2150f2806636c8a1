"""The campaigns on dask.distributed: a LocalCluster of worker processes (one thread
each) by default, or the scheduler at an address.

A worker process lost mid-campaign (killed, out of memory, ``os._exit``) is replaced by
its nanny and the scheduler gives the campaign to a worker again, up to ``retries``
times for a LocalCluster (dask's ``distributed.scheduler.allowed-failures``; a scheduler
given by address follows its own configuration); beyond, the campaign is recorded as
failed ("worker lost"). A campaign that raises is recorded as failed by the task itself
(`rig.ensemble.campaign`), so nothing is retried that would fail again. Each result is
handed to ``on_result`` as it arrives, in the client's process.

The workers must see the protocol, the sim config files and the output directory at the
same paths as the client (one machine, or a shared file system).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from typing import Any

CONNECT_TIMEOUT_S = 10.0  # how long a scheduler given by address has to answer


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_tasks(tasks: Sequence[dict[str, Any]], on_result: Callable[[dict[str, Any]], None], *,
              scheduler: str | None = None, workers: int | None = None,
              retries: int = 2) -> dict[str, Any]:
    """Run every task (`rig.ensemble.campaign.run_campaign`); returns what ran it
    (``cluster``: the scheduler's address, ``workers``: how many, ``threads``)."""
    import dask
    from distributed import Client, LocalCluster, as_completed

    from rig.ensemble.campaign import clean, run_campaign

    cluster = None
    with dask.config.set({"distributed.scheduler.allowed-failures": retries,
                          "distributed.worker.daemon": False}):
        if scheduler is None:
            n = workers or default_workers()
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR,
                                   scheduler_kwargs={"host": "127.0.0.1"},
                                   host="127.0.0.1")
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise OSError(f"--scheduler {scheduler}: no dask scheduler "
                                         f"answers there ({exc}); start one (dask "
                                         "scheduler) or leave --scheduler out for a "
                                         "local cluster") from None
        try:
            info = client.scheduler_info()
            ws = info.get("workers", {})
            about = {"cluster": client.scheduler.address, "workers": len(ws),
                     "threads": sum(int(w.get("nthreads", 1)) for w in ws.values())}
            futures = {client.submit(run_campaign, t, key=f"campaign-{t['key']}-{t['token']}",
                                     pure=False, retries=0): t for t in tasks}
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    result = fut.result()
                except Exception as exc:  # KilledWorker: lost more often than allowed
                    result = clean({k: task[k] for k in (
                        "key", "variant", "index", "sim_seed", "order_seed", "command",
                        "protocol", "sim_config")})
                    lost = type(exc).__name__ == "KilledWorker"
                    result.update(status="failed", message=(
                        f"worker lost {retries + 1} times while running it ({exc})" if lost
                        else f"{type(exc).__name__}: {exc}"))
                on_result(result)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return about
