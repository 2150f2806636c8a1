"""The worker thread: one job at a time, oldest first (a run to resume before any
other), none while the queue is held or a fault stops it.

A faulted job stops the queue when the failure policy is ``stop`` (``clear`` lets it go
on), or the next job starts when it is ``continue``. The thread outlives any one job: an
unexpected error in the daemon's own code faults that job and the queue goes on as its
policy says.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from rig.daemon.current import Current
from rig.daemon.job import JobRunner
from rig.errors import ConfigError

log = logging.getLogger("rig.daemon")

ON_FAILURE = ("stop", "continue")


class QueueLoop:
    def __init__(self, current: Current, runner: JobRunner, *, on_failure: str,
                 changed: Callable[[], None]) -> None:
        if on_failure not in ON_FAILURE:
            raise ConfigError(f"on_failure must be one of {ON_FAILURE}, not {on_failure!r}")
        self.current = current
        self.db = current.db
        self.runner = runner
        self.on_failure = on_failure
        self.changed = changed

    def run(self) -> None:
        """The thread's body: until the daemon stops."""
        while True:
            job = self.current.claim_next()
            if job is None:
                return
            self._one(job)

    def _one(self, job: dict[str, Any]) -> None:
        jid = job["id"]
        status = "faulted"
        try:
            try:
                status = self.runner.run(job)
            except Exception:  # the worker must outlive any one job
                log.exception("job %s failed in the daemon", jid)
                self.db.update(jid, status="faulted", ended=time.time(),
                               reason="daemon error (see its log)")
            if status == "faulted":
                self._failed(jid)
        finally:
            self.current.release()
            self.changed()

    def _failed(self, jid: int) -> None:
        if self.on_failure != "stop":
            return
        with self.current.lock:
            self.current.set_fault(jid)
            self.db.log("queue", f"job {jid} failed: the queue stops (failure policy "
                        "'stop'); `rig` clear to go on", jid)
