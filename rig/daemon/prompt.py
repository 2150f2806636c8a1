"""The operator step a run waits on: asked in the engine's thread, answered by
``confirm`` (an HTTP thread), or ended by an abort or the daemon stopping.

A confirmation answers one prompt, by its number: one sent for a prompt that has
meanwhile ended cannot answer the next one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rig.daemon.controls import Refused
from rig.daemon.current import Current


class OperatorPrompt:
    def __init__(self, current: Current, changed: Callable[[], None]) -> None:
        self.current = current
        self.changed = changed  # status changed: tell the queue's readers
        self._asked = 0  # prompts asked so far: the last one's number
        self._answered = 0  # the number of the last prompt confirmed

    def ask(self, message: str) -> None:
        """Block the engine's thread until `confirm` (or an abort, or the daemon stops:
        then `rig.engine.executor.Interrupted`)."""
        from rig.engine.executor import Interrupted

        cur = self.current
        with cur.lock:
            self._asked += 1
            number = self._asked
            eng = cur.engine
            # What the instruments confirmed before anyone reaches into the cell.
            safety = eng.progress.safety if eng is not None else None
            cur.prompt = {"id": number, "message": message, "job": cur.job_id,
                          "since": time.time(), "safety": safety}
            job_id = cur.job_id
        cur.db.log("operator", f"waiting for the operator: {message} (rig confirm)", job_id)
        self.changed()
        try:
            with cur.lock:
                while self._answered != number and cur.interruption is None:
                    cur.lock.wait(0.5)
                reason = cur.interruption
        finally:
            with cur.lock:
                cur.prompt = None
            self.changed()
        if reason is not None:
            raise Interrupted(reason)

    def confirm(self, prompt_id: int | None = None) -> str:
        cur = self.current
        with cur.lock:
            p = cur.prompt
            if p is None:
                raise Refused("no operator step is waiting for a confirmation")
            if prompt_id is not None and prompt_id != p["id"]:
                raise Refused(f"prompt {prompt_id} is not the one waiting (that is "
                              f"{p['id']}: {p['message']!r})")
            self._answered = p["id"]
            cur.lock.notify_all()
            job_id = cur.job_id
        msg = f"operator confirmed: {p['message']}"
        cur.db.log("confirm", msg, job_id)
        return msg
