"""The operator's requests on the queue and the running job: pause, resume, abort,
cancel, resume a job, clear a fault (the operator prompt's confirm is in
`rig.daemon.prompt`).

Queue rules. ``pause`` holds the daemon: the running job pauses at its next unit
boundary and no new job starts until ``resume``. ``abort`` stops the running job in the
safe state and holds the queue (nothing moves again until someone says ``resume``).

Each request checks the state and acts in one step under `Current.lock`, and asks the
engine through its atomic requests (`rig.engine.runner.Engine.request_abort` ...: False
once its run has ended), so what the answer says is what happens:

- a job the queue has taken but whose engine does not exist yet is paused or aborted
  all the same (the request is handed to the engine as it attaches);
- a job whose run has already ended cannot be aborted (409, nothing changed) and is not
  said to pause.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rig.daemon.current import Current
from rig.errors import RigError


class Refused(RigError):
    """A request the daemon's current state does not allow (HTTP 409)."""


class UnknownJob(RigError):
    """No job with that id (HTTP 404)."""


class Controls:
    def __init__(self, current: Current, changed: Callable[[], None]) -> None:
        self.current = current
        self.db = current.db
        self.changed = changed  # the queue or the run changed: tell status readers

    def pause(self) -> str:
        cur = self.current
        with cur.lock:
            cur.set_held(True)
            jid, eng = cur.job_id, cur.engine
            if jid is None:
                msg = "the queue is held: no job starts until resume"
            elif eng is None or eng.request_pause():  # None: asked as the engine attaches
                msg = f"job {jid} pauses at its next unit boundary; the queue is held"
            else:
                msg = (f"the queue is held: job {jid}'s run has already ended "
                       f"({eng.state.value}); no job starts until resume")
            self.db.log("pause", msg, jid)
        self.changed()
        return msg

    def resume(self) -> str:
        """Release the hold: the paused job goes on, waiting runs are queued to resume."""
        cur = self.current
        with cur.lock:
            cur.set_held(False)
            woken = [j["id"] for j in self.db.jobs(("waiting",))
                     if self.db.transition(j["id"], ("waiting",), status="queued",
                                           reason="resumed")]
            jid, eng = cur.job_id, cur.engine
            parts = ["the queue runs"]
            if eng is not None and eng.request_resume():
                parts.append(f"job {jid} resumes")
            if woken:
                parts.append("interrupted run(s) of job " + ", ".join(map(str, woken))
                             + " resume")
            if cur.fault:
                parts.append(f"but job {cur.fault} faulted and stopped the queue: `clear` it")
            msg = "; ".join(parts)
            self.db.log("resume", msg, jid)
        self.changed()
        return msg

    def abort(self, reason: str) -> str:
        cur = self.current
        with cur.lock:
            jid, eng = cur.job_id, cur.engine
            if jid is None:
                raise Refused("no job is running: nothing to abort (cancel a queued job "
                              "with `rig cancel JOB`)")
            if eng is not None and not eng.request_abort(reason):
                raise Refused(f"job {jid}'s run has already ended ({eng.state.value}): "
                              "nothing to abort")
            # no engine yet: it is asked as it attaches (`Current.attach`)
            cur.abort_reason = cur.abort_reason or reason
            cur.set_held(True)
            cur.lock.notify_all()  # an operator prompt waiting ends
            msg = f"job {jid} aborts ({reason}); the queue is held until resume"
            self.db.log("abort", msg, jid)
        self.changed()
        return msg

    def cancel(self, job_id: int) -> dict[str, Any]:
        with self.current.lock:
            job = self._job(job_id)
            if job["status"] == "running":
                raise Refused(f"job {job_id} is running: abort it with `rig abort`")
            if not self.db.transition(job_id, ("queued", "waiting"), status="cancelled",
                                      ended=time.time(), reason="cancelled"):
                raise Refused(f"job {job_id} is {job['status']}: only a queued or waiting "
                              "job can be cancelled")
            self.db.log("cancel", f"job {job_id} cancelled", job_id)
        self.changed()
        return self._job(job_id)

    def resume_job(self, job_id: int) -> dict[str, Any]:
        """Queue an interrupted, aborted or faulted job's run to continue where it stopped."""
        with self.current.lock:
            job = self._job(job_id)
            if not job.get("run_file") or not self.db.transition(
                    job_id, ("waiting", "aborted", "faulted"), status="queued", resume=1,
                    reason="resume requested"):
                raise Refused(f"job {job_id} is {job['status']}: only a waiting, aborted or "
                              "faulted job with a run file can be resumed")
            self.db.log("resume", f"job {job_id} queued to resume its run", job_id)
        self.changed()
        return self._job(job_id)

    def clear(self) -> str:
        cur = self.current
        with cur.lock:
            if not cur.fault:
                raise Refused("no fault holds the queue")
            msg = f"fault of job {cur.fault} cleared; the queue goes on"
            cur.set_fault(None)
            self.db.log("clear", msg)
        self.changed()
        return msg

    def _job(self, job_id: int) -> dict[str, Any]:
        job = self.db.job(job_id)
        if job is None:
            raise UnknownJob(f"no job {job_id}")
        return job
