"""One job, from its claim to its status in the queue: the protocol loaded (the text the
bounded validation accepted at submit, or, to resume, the run's recorded copies), then
`rig.engine.session.run_plan`, the same code as ``rig run``, with the daemon's hooks.

How the run's end maps to the job's status: done and faulted as the engine says; an
interrupted run is ``interrupted`` when the daemon stopped (its next start decides, as
after a crash), ``aborted`` when the operator aborted it, else ``waiting`` (for
``rig continue``). A job that fails before its run starts (a protocol changed since its
submission, an instrument that does not answer) is ``faulted``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rig.daemon.current import Current
from rig.daemon.rigs import RigHandle
from rig.errors import RigError


class JobRunner:
    """Runs claimed jobs through `run_plan` with the engine's three hooks: ``operator``
    (an operator step), ``listener`` (its events), and `Current.attach` (its engine)."""

    def __init__(self, current: Current, rig: RigHandle, runs_dir: Path, *,
                 operator: Callable[[str], None],
                 listener: Callable[[str, str, dict[str, Any]], None],
                 starting: Callable[[], None], changed: Callable[[], None],
                 notifier: Any = None) -> None:
        self.current = current
        self.db = current.db
        self.rig = rig
        self.runs_dir = Path(runs_dir)
        self.operator, self.listener = operator, listener
        self.starting = starting  # a new run starts: the displays forget the last one's
        self.changed = changed
        #: `rig.notify.Notifier` (or None): told every event and each job's end
        self.notifier = notifier

    def run(self, job: dict[str, Any]) -> str:
        """Run the claimed ``job``; its status at the end."""
        jid = job["id"]
        self.db.update(jid, status="running", started=time.time(), reason="")
        self.starting()
        self.changed()
        resume = bool(job["resume"]) and bool(job.get("run_file"))
        note = self.notifier
        if note is not None:
            note.start_run(str(job.get("name") or job["protocol"]), job.get("run_file"), jid)
        try:
            plan, paths = self._load(job, resume)
            self.db.log("start", f"job {jid} {'resumes' if resume else 'starts'}: "
                        f"{plan.name} -> {paths.run_file}", jid)
            outcome = self._run_plan(plan, paths, resume, jid)
        except RigError as exc:
            self.db.update(jid, status="faulted", ended=time.time(), reason=str(exc))
            self.db.log("fault", f"job {jid}: {exc}", jid)
            if note is not None:
                note.finish("faulted", f"job {jid} did not run: {exc}")
            return "faulted"
        status = outcome.status
        fields: dict[str, Any] = {"ended": time.time(), "reason": outcome.reason,
                                  "exit_code": outcome.exit_code, "counts": outcome.counts}
        if status == "interrupted":
            # the engine has ended: no abort can be accepted any more, these are final
            cur = self.current
            if cur.stopping is not None:
                status = "interrupted"  # the next start decides, as after a crash
            elif cur.abort_reason is not None:
                status = "aborted"
            else:
                status = "waiting"
            fields["resume"] = 1
        self.db.update(jid, status=status, **fields)
        self.db.log("end", f"job {jid} {status}: {outcome.reason}", jid)
        if note is not None:
            note.finish(status, outcome.reason, unsafe=[c.line() for c in outcome.unsafe],
                        safety=[c.line() for c in outcome.safety], counts=outcome.counts)
        return status

    def _load(self, job: dict[str, Any], resume: bool) -> tuple[Any, Any]:
        from rig.daemon.validation import read_checked
        from rig.engine.resume import resume_sources
        from rig.engine.session import RunPaths, new_run_paths
        from rig.protocol import loads_protocol

        jid = job["id"]
        if resume:
            paths = RunPaths.of(job["run_file"])
            src = resume_sources(paths)  # the originals, or the run file's copies
            for note in src.notes:
                self.db.log("resume", f"job {jid}: {note}", jid)
            plan = loads_protocol(src.protocol_text, src.protocol_path,
                                  seed=src.started.get("seed"), rig=self.rig.validation)
            return plan, paths
        # Parsed here only if it is the text the bounded validation accepted.
        path = Path(job["protocol"])
        text = read_checked(path, job["sha256"])
        plan = loads_protocol(text, path, seed=job["options"].get("seed"),
                              rig=self.rig.validation)
        paths = new_run_paths(self.runs_dir, plan.name)
        # the run file is known to the queue before the run can move anything
        self.db.update(jid, run_file=str(paths.run_file))
        self.changed()
        return plan, paths

    def _run_plan(self, plan: Any, paths: Any, resume: bool, jid: int) -> Any:
        from rig.engine.session import run_plan

        note = self.notifier
        if note is not None:
            note.start_run(plan.name, paths.run_file, jid)

        def attach(engine: Any) -> None:
            self.current.attach(engine)
            if note is not None:
                note.attach(engine)
            self.changed()

        listener = self.listener
        if note is not None:
            def listener(kind: str, message: str, data: dict[str, Any]) -> None:
                self.listener(kind, message, data)
                note(kind, message, data)

        return run_plan(plan, self.rig.config, paths, resume=resume,
                        operator=self.operator, mount=self.rig.mount,
                        restore_world=self.rig.restore_world, listener=listener,
                        engine_hook=attach,
                        extra={"sim": self.rig.sim_flag, "sim_seed": self.rig.sim_seed,
                               "daemon_job": jid})
