"""`rig run --sim` in this process, with one process fault at one phase (the fault
matrix's child): ``faultchild.py PROTOCOL OUT PHASE FAULT RIG``.

FAULT is ``SIGTERM`` (sent to this process), ``kill -9`` (SIGKILL to this process) or
``disk full`` (from that moment the run file may grow by 256 kB beyond the writer's
reserve, then no more: RLIMIT_FSIZE, so a later write fails with EFBIG as on a full
disk; the run file is flushed at every block, so that where the refusal falls does not
depend on the machine's speed: a flush once a wall second met it in CI at the first
block of a phase, whose samples were then lost). The run goes
through `rig.cli.main`, signal handlers and all. Writes OUT/child.json: the run file,
whether the fault was injected, the delivered force samples at the first fault, and
what the simulated instruments said after the run.
"""

from __future__ import annotations

import json
import os
import resource
import signal
import sys
import time
from pathlib import Path
from typing import Any

from enginekit import Delivered

import rig.cli.run as runcmd
import rig.engine.session as session
from rig.cli import main


def run_child(proto: str, out: str, phase: str, fault: str, rig: str) -> int:
    report: dict[str, Any] = {"injected": False}
    out_dir = Path(out)
    real_run_plan = session.run_plan
    real_sim = runcmd.simulated_rig

    def simulated_rig(seed: int, config: Any = None, **kw: Any):
        return real_sim(seed, config, rig_config=Path(rig))

    def write() -> None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "child.json").write_text(json.dumps(report), encoding="utf-8")

    def run_plan(plan: Any, rig_cfg: Any, paths: Any, **kw: Any) -> Any:
        sim = kw["mount"].__self__.sim  # SimHooks.mount
        counter = Delivered(sim)
        report["run_file"] = str(paths.run_file)
        their_hook, their_listener = kw["engine_hook"], kw["listener"]

        def inject(t_s: float) -> None:
            if report["injected"]:
                return
            report["injected"] = True
            report["t_injected"] = t_s
            report["wall_injected"] = time.monotonic()
            write()
            if fault == "SIGTERM":
                os.kill(os.getpid(), signal.SIGTERM)
            elif fault == "kill -9":
                os.kill(os.getpid(), signal.SIGKILL)
            elif fault == "disk full":
                ignore = signal.SIG_IGN
                signal.signal(signal.SIGXFSZ, ignore)
                # The disk fills a little after this moment: 256 kB more than the space
                # the writer keeps in reserve to end the unit and close the file.
                from rig.storage import RunFile

                size = Path(paths.run_file).stat().st_size
                limit = size + RunFile.reserve_bytes + 256 * 1024
                resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))

        def hook(engine: Any) -> None:
            their_hook(engine)

            def block(name: str, blk: Any) -> None:
                if name == phase:
                    inject(engine.executor.t_s)

            engine.add_block_listener(block)

        def listener(kind: str, message: str, data: dict[str, Any]) -> None:
            their_listener(kind, message, data)
            if phase == "operator" and kind == "operator":
                inject(data.get("t_s", 0.0))
            if kind == "safe_state" and message.startswith("rig "):  # the summary: last
                report["wall_safe"] = time.monotonic()
            if kind == "fault" and "at_fault" not in report:
                report["at_fault"] = {"t": data["t_s"], "kind": data["fault"],
                                      "force": counter.counts.get("force", 0)}

        kw.update(engine_hook=hook, listener=listener)
        try:
            return real_run_plan(plan, rig_cfg, paths, **kw)
        finally:
            resource.setrlimit(resource.RLIMIT_FSIZE,
                               (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
            report["world_unsafe"] = sim.world().unsafe()
            write()

    if fault == "disk full":
        import rig.storage.runfile as runfile

        runfile.FLUSH_INTERVAL_S = 0.0
    session.run_plan = run_plan
    runcmd.simulated_rig = simulated_rig
    code = main(["run", proto, "--sim", "--out", out])
    write()
    return code


if __name__ == "__main__":
    sys.exit(run_child(*sys.argv[1:6]))
