"""The daemon's worker: one job at a time through `rig.engine.session.run_plan`, the same
code as ``rig run``; the operator's requests; crash recovery at start.

`Worker` puts together the parts, each with one job:

- `rig.daemon.current` what the daemon is doing now, under one lock (the requests'
  check-then-act cannot be overtaken by the worker);
- `rig.daemon.queueloop` the worker thread: the next runnable job, the failure policy;
- `rig.daemon.job` one job: its protocol loaded, run, its status in the queue;
- `rig.daemon.controls` pause, resume, abort, cancel, resume a job, clear a fault;
- `rig.daemon.prompt` the operator step the run waits on, and its confirmation;
- `rig.daemon.feed` the log, the stream and the dashboard's points and samples, read
  from the engine's events and progress;
- `rig.daemon.recovery` the decisions about interrupted runs at start.
"""

from __future__ import annotations

import threading
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rig.daemon.activity import LABELS, activity, eta_frozen
from rig.daemon.controls import Controls, Refused, UnknownJob
from rig.daemon.current import Current
from rig.daemon.feed import FAULT_KINDS, Feed
from rig.daemon.job import JobRunner
from rig.daemon.prompt import OperatorPrompt
from rig.daemon.queueloop import ON_FAILURE, QueueLoop
from rig.daemon.recovery import recover, recovery_decision
from rig.daemon.rigs import RigHandle
from rig.daemon.state import StateDB
from rig.daemon.stream import Broadcaster

__all__ = ["FAULT_KINDS", "ON_FAILURE", "Refused", "UnknownJob", "Worker",
           "recovery_decision"]


class Worker:
    def __init__(self, db: StateDB, rig: RigHandle, bus: Broadcaster, runs_dir: Path, *,
                 on_failure: str = "stop", validator: Any = None,
                 notifier: Any = None) -> None:
        self.db, self.rig, self.bus = db, rig, bus
        self.validator = validator  # rig.daemon.validation.Validator; None: made at need
        self.current = Current(db)
        self.feed = Feed(self.current, bus, self.status)
        self.prompts = OperatorPrompt(self.current, self._changed)
        self.controls = Controls(self.current, self._changed)
        runner = JobRunner(self.current, rig, runs_dir, operator=self.prompts.ask,
                           listener=self.feed.on_event, starting=self.feed.new_run,
                           changed=self._changed, notifier=notifier)
        self.queue = QueueLoop(self.current, runner, on_failure=on_failure,
                               changed=self._changed)
        self._thread: threading.Thread | None = None
        self._validator_lock = threading.Lock()
        self._queue_info: dict[str, Any] = {}
        #: one refresh at a time: two submits' refreshes interleaved could leave the
        #: older count last (50 queued shown for 51 in CI)
        self._queue_info_lock = threading.Lock()
        self._refresh_queue_info()

    # ---- life ----------------------------------------------------------------------
    def recover(self) -> list[str]:
        """Called before `start`: safe state, then decide for every interrupted job."""
        notes = recover(self.db, self.rig)
        self._refresh_queue_info()
        return notes

    def start(self) -> None:
        self.feed.start_threads(self.rig.config)
        self._thread = threading.Thread(target=self.queue.run, name="rig-worker",
                                        daemon=True)
        self._thread.start()

    def stop(self, reason: str, timeout: float = 60.0) -> None:
        """Stop the running job in its safe state (resumable at the next start)."""
        self.current.stop(reason)
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # what the daemon is doing now (read-only views of `current`)
    @property
    def engine(self) -> Any:
        return self.current.engine

    @property
    def job_id(self) -> int | None:
        return self.current.job_id

    @property
    def prompt(self) -> dict[str, Any] | None:
        return self.current.prompt

    @property
    def held(self) -> bool:
        return self.current.held

    @property
    def fault(self) -> str | None:
        return self.current.fault

    @property
    def on_failure(self) -> str:
        return self.queue.on_failure

    # ---- submissions ---------------------------------------------------------------
    def validate(self, protocol: Path, seed: int | None = None) -> Any:
        """What the queue keeps of the protocol (`rig.daemon.validation.Checked`), or
        `rig.protocol.ProtocolError` with every file:line problem. The parse runs in a
        child process bounded in time and memory, never in the daemon: a runaway one
        (an exploding unit expression, a huge expansion) cannot stall the run or the API.
        """
        validator = self.validator
        if validator is None:  # the service gives one with its limits; else the defaults
            from rig.daemon.validation import Validator

            with self._validator_lock:
                validator = self.validator or Validator.for_rig(self.rig)
                self.validator = validator
        return validator.validate(protocol, seed)

    def submit(self, protocol: Path, options: dict[str, Any]) -> dict[str, Any]:
        checked = self.validate(protocol, options.get("seed"))
        job = self.db.submit(str(protocol), checked.name, checked.sha256, options,
                             units_total=checked.units_total, estimated_s=checked.estimated_s)
        self.db.log("submit", f"job {job['id']}: {protocol} ({checked.units_total} units, "
                    f"about {checked.estimated_s:.0f} s of rig time)", job["id"])
        self._changed()
        return job

    # ---- the operator's requests (rig.daemon.controls, rig.daemon.prompt) ----------
    def pause(self) -> str:
        return self.controls.pause()

    def resume(self) -> str:
        return self.controls.resume()

    def resume_job(self, job_id: int) -> dict[str, Any]:
        return self.controls.resume_job(job_id)

    def abort(self, reason: str) -> str:
        return self.controls.abort(reason)

    def cancel(self, job_id: int) -> dict[str, Any]:
        return self.controls.cancel(job_id)

    def confirm(self, prompt_id: int | None = None) -> str:
        return self.prompts.confirm(prompt_id)

    def clear(self) -> str:
        return self.controls.clear()

    # ---- status --------------------------------------------------------------------
    @staticmethod
    def _activity(cur: Any, eng: Any, fault: Any) -> tuple[str, str]:
        """The engine's state and what a person is told it is doing."""
        state = str(eng.state.value) if eng is not None else "idle"
        doing = (activity(state, prompt=cur.prompt is not None, unsafe=bool(eng.progress.unsafe))
                 if eng is not None else "faulted" if fault else "idle")
        return state, doing

    def running_activity(self) -> tuple[int | None, str]:
        """The running job's id (None when none runs) and its activity: what the job
        list needs, without building the whole status."""
        cur = self.current
        eng = cur.engine
        job = self._queue_info["job"]
        _, doing = self._activity(cur, eng, cur.fault)
        return (int(job["id"]) if job else None), doing

    def status(self) -> dict[str, Any]:
        cur = self.current
        eng, fault, held = cur.engine, cur.fault, cur.held  # each read once
        info = self._queue_info
        queue_state = "faulted" if fault else "held" if held else "running"
        state, doing = self._activity(cur, eng, fault)
        return {
            "state": state,
            "activity": doing,  # what a person is told: rig.daemon.activity
            "activity_label": LABELS[doing],
            "eta_frozen": eta_frozen(doing),
            "queue_state": queue_state,
            "held": held,
            "fault_job": int(fault) if fault else None,
            "on_failure": self.queue.on_failure,
            "job": info["job"],
            "progress": asdict(eng.progress) if eng is not None else None,
            "prompt": cur.prompt,
            "queued": info["queued"],
            "waiting": info["waiting"],
            "recent_faults": list(self.feed.faults),  # of the current run
        }

    def _changed(self) -> None:
        self._refresh_queue_info()
        with self.current.lock:
            self.current.lock.notify_all()
        self.bus.publish("status", self.status())

    def _refresh_queue_info(self) -> None:
        # what status needs from the database, read when something changed rather than
        # at every status request (those must stay fast while the engine acquires)
        with self._queue_info_lock:
            job_id = self.current.job_id
            self._queue_info = {
                "job": self.db.job(job_id) if job_id is not None else None,
                "queued": len(self.db.jobs(("queued",))),
                "waiting": len(self.db.jobs(("waiting",))),
            }
