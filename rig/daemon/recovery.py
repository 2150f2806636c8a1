"""Crash recovery at the daemon's start, before the worker thread exists.

The rig is put in its safe state; a job left ``running`` (crash, power cut) or
``interrupted`` (SIGTERM) is looked up through its run's journal and, as its protocol's
resume policy says (see `recovery_decision`), queued to resume first or left ``waiting``
for ``rig continue``. The decision goes to the journal and to the daemon's log before
anything can move.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from rig.daemon.rigs import RigHandle
from rig.daemon.state import StateDB
from rig.errors import ConfigError, RigError

log = logging.getLogger("rig.daemon")


def recovery_decision(plan: Any) -> tuple[str, str]:
    """``("resume" | "wait", why)`` for a run interrupted by a crash.

    A protocol may say it (``resume.after_crash: resume|wait``, once the protocol
    language has it); otherwise an attended protocol waits for the operator, who must
    look at the cell before anything moves, and an unattended one resumes by itself.
    """
    policy = getattr(plan, "resume", None)
    said = getattr(policy, "after_crash", None)
    if said in ("resume", "wait"):
        return str(said), f"the protocol's resume policy says after_crash: {said}"
    if getattr(plan, "attended", False):
        return "wait", "an attended protocol: the operator checks the cell first"
    return "resume", "an unattended protocol resumes by itself"


def recover(db: StateDB, rig: RigHandle) -> list[str]:
    """Safe state, then a decision for every interrupted job; what was said, in words."""
    said = rig.safe_state()
    db.log("daemon_start", f"rig safe state at start: {said}")
    notes = [said]
    for job in db.jobs(("running", "interrupted")):
        note = recover_job(db, rig, job)
        db.log("recovery", note, job["id"])
        log.info("%s", note)
        notes.append(note)
    return notes


def recover_job(db: StateDB, rig: RigHandle, job: dict[str, Any]) -> str:
    from rig.engine.resume import resume_sources
    from rig.engine.session import RunPaths, resume_plan_args
    from rig.protocol import loads_protocol
    from rig.storage import Journal

    jid = job["id"]
    if not job.get("run_file"):
        db.update(jid, status="queued", resume=0, reason="requeued after a restart "
                  "(the run had not started)")
        return f"job {jid}: no run had started; queued again"
    paths = RunPaths.of(job["run_file"])
    if not paths.journal.exists():
        db.update(jid, status="queued", resume=0, run_file=None,
                  reason="requeued after a restart (no journal: nothing recorded)")
        return f"job {jid}: its run had recorded nothing; queued again from the start"
    try:
        started = resume_plan_args(paths)
    except ConfigError as exc:
        if "already complete" in str(exc):
            db.update(jid, status="done", ended=time.time(),
                      reason="every unit ran (found complete at restart)")
            return f"job {jid}: the run was complete"
        db.update(jid, status="faulted", ended=time.time(), reason=str(exc))
        return f"job {jid}: cannot resume: {exc}"
    try:
        # Only text the journal vouches for (sha256) is parsed in the daemon: the
        # original if unchanged, else the run file's copy.
        src = resume_sources(paths)
        plan = loads_protocol(src.protocol_text, src.protocol_path,
                              seed=started.get("seed"), rig=rig.validation)
        decision, why = recovery_decision(plan)
    except RigError as exc:
        decision, why = "wait", f"the protocol no longer loads ({exc})"
    done = len(Journal(paths.journal).done())
    # Recorded in the run's own journal before anything can move ("wall" is left out
    # on purpose: the engine measures the rig's idle time from the journal's walls).
    Journal(paths.journal).append({"event": "daemon_recovery", "decision": decision,
                                   "why": why, "job": jid, "at": time.time()})
    if decision == "resume":
        db.update(jid, status="queued", resume=1,
                  reason=f"interrupted; resumes first ({why})")
    else:
        db.update(jid, status="waiting", resume=1,
                  reason=f"interrupted; waits for `rig continue` ({why})")
    return (f"job {jid}: run {paths.run_file.name} interrupted with {done} units "
            f"finished: {decision} ({why})")
