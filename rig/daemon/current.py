"""What the daemon is doing now, shared by its threads: the job the worker runs and its
engine, the operator prompt, the queue's hold and fault, and what was asked of the run
(an abort, the daemon stopping).

The worker's thread, the engine's thread and the HTTP threads all read and change it,
so every check-then-act on it happens under `Current.lock`: an operator's request that
looks at the state and then acts (`rig.daemon.controls`) cannot be overtaken by the
worker taking a job, attaching its engine or letting it go in between. What the engine
itself decides (a run that has ended refuses a request) is atomic on the engine's side
(`rig.engine.states.StateMachine.if_live`).

Lock order: `Current.lock`, then the engine's state machine, never the other way (the
engine tells its listeners with its own lock released). Nothing waits on a dashboard or
an instrument under `Current.lock`; status reads it without the lock (one read per field).
"""

from __future__ import annotations

import threading
from typing import Any

from rig.daemon.state import StateDB


class Current:
    """The daemon's present: read anywhere, changed under ``lock`` only."""

    def __init__(self, db: StateDB) -> None:
        #: Also the worker's wake-up: notified when something may let a job start, or
        #: may end an operator's wait.
        self.lock = threading.Condition()
        self.db = db
        self.held = db.setting("held") == "1"
        self.fault: str | None = db.setting("queue_fault") or None
        self.engine: Any = None  # rig.engine.runner.Engine of the running job
        self.job_id: int | None = None  # from the job's claim to the end of its run
        self.prompt: dict[str, Any] | None = None
        self.stopping: str | None = None  # the daemon stops: why
        self.abort_reason: str | None = None  # an abort accepted for the running job

    # ---- the queue (persistent; the caller holds the lock) -----------------------
    def set_held(self, held: bool) -> None:
        self.held = held
        self.db.set_setting("held", "1" if held else "0")

    def set_fault(self, job_id: int | None) -> None:
        self.fault = None if job_id is None else str(job_id)
        self.db.set_setting("queue_fault", self.fault or "")

    # ---- the worker's side ---------------------------------------------------------
    def claim_next(self) -> dict[str, Any] | None:
        """Wait until a job may start (not held, no fault, one queued) and claim it (the
        queue says it runs from here on); None when the daemon stops."""
        with self.lock:
            while self.stopping is None:
                if not self.held and not self.fault:
                    job = self.db.next_queued()
                    # atomic in the database too: a job cancelled since is not taken
                    if job is not None and self.db.transition(job["id"], ("queued",),
                                                              status="running"):
                        self.job_id, self.abort_reason = job["id"], None
                        return job
                    if job is not None:
                        continue
                self.lock.wait(1.0)
            return None

    def attach(self, engine: Any) -> None:
        """The running job's engine exists: what was asked before it did (a pause, an
        abort, the daemon stopping) is asked of it now, in the same step."""
        with self.lock:
            self.engine = engine
            if self.held:  # paused before the run reached its first unit
                engine.request_pause()
            reason = self.stopping or self.abort_reason
            if reason is not None:
                engine.request_abort(reason)

    def release(self) -> None:
        """The job's run is over: no engine, no job, no prompt."""
        with self.lock:
            self.engine, self.job_id, self.prompt = None, None, None
            self.lock.notify_all()

    def stop(self, reason: str) -> None:
        """The daemon stops: the running job in its safe state, every wait ended."""
        with self.lock:
            self.stopping = reason
            if self.engine is not None:
                self.engine.request_abort(reason)
            self.lock.notify_all()

    @property
    def interruption(self) -> str | None:
        """Why the running job must stop (the daemon stopping, or an abort), or None."""
        return self.stopping or self.abort_reason
