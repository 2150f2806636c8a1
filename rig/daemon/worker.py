"""The job thread: one job at a time through `rig.engine.session.run_plan`, the same code
as ``rig run``; pause, resume, abort, confirm; crash recovery at start.

Queue rules. ``pause`` holds the daemon: the running job pauses at its next unit
boundary and no new job starts until ``resume``. ``abort`` stops the running job in the
safe state and holds the queue (nothing moves again until someone says ``resume``). A
faulted job stops the queue when the failure policy is ``stop`` (``clear`` lets it go on),
or the next job starts when it is ``continue``.

Recovery. At start, before anything moves: the rig is put in its safe state; a job left
``running`` (crash, power cut) or ``interrupted`` (SIGTERM) is looked up through its run's
journal and, as its protocol's resume policy says (see `recovery_decision`), queued to
resume first or left ``waiting`` for ``rig resume``. The decision goes to the journal and
to the daemon's log before the worker thread starts.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from rig.daemon.rigs import RigHandle
from rig.daemon.state import StateDB
from rig.daemon.stream import SAMPLE_HZ, Broadcaster
from rig.errors import ConfigError, RigError

log = logging.getLogger("rig.daemon")

ON_FAILURE = ("stop", "continue")
#: engine events that `rig status` lists as the run's recent faults and suspensions
FAULT_KINDS = frozenset({"fault", "suspended", "recovered", "skip", "retry"})


class Refused(RigError):
    """A request the daemon's current state does not allow (HTTP 409)."""


class UnknownJob(RigError):
    """No job with that id (HTTP 404)."""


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


class Worker:
    def __init__(self, db: StateDB, rig: RigHandle, bus: Broadcaster, runs_dir: Path, *,
                 on_failure: str = "stop", validator: Any = None) -> None:
        if on_failure not in ON_FAILURE:
            raise ConfigError(f"on_failure must be one of {ON_FAILURE}, not {on_failure!r}")
        self.db, self.rig, self.bus = db, rig, bus
        self.validator = validator  # rig.daemon.validation.Validator; None: made at need
        self.runs_dir = Path(runs_dir)
        self.on_failure = on_failure
        self.held = db.setting("held") == "1"
        self.fault = db.setting("queue_fault") or None
        self.engine: Any = None
        self.job_id: int | None = None
        self.prompt: dict[str, Any] | None = None
        self._prompt_n = 0
        self._confirmed = threading.Event()
        self._wake = threading.Condition()
        self._stopping: str | None = None
        self._abort_reason: str | None = None
        self._thread: threading.Thread | None = None
        self._sampler: threading.Thread | None = None
        self._pull_forces: list[float] = []
        self._accel_rms: float | None = None
        self._unit: dict[str, Any] = {}
        self._cell: Any = None
        self._faults: collections.deque[dict[str, Any]] = collections.deque(maxlen=5)
        self._queue_info: dict[str, Any] = {}
        self._refresh_queue_info()

    # ---- life ----------------------------------------------------------------------
    def start(self) -> None:
        # rig.analysis (scipy) takes seconds to import: off the start-up path, and done
        # before the first finished pull needs it for its mu_eff point
        threading.Thread(target=self._load_cell, name="rig-analysis-import",
                         daemon=True).start()
        self._thread = threading.Thread(target=self._loop, name="rig-worker", daemon=True)
        self._thread.start()
        self._sampler = threading.Thread(target=self._sample_loop, name="rig-sampler",
                                         daemon=True)
        self._sampler.start()

    def stop(self, reason: str, timeout: float = 60.0) -> None:
        """Stop the running job in its safe state (resumable at the next start)."""
        self._stopping = reason
        if self.engine is not None:
            self.engine.request_abort(reason)
        self._confirmed.set()
        with self._wake:
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ---- recovery ------------------------------------------------------------------
    def recover(self) -> list[str]:
        """Called before `start`: safe state, then decide for every interrupted job."""
        said = self.rig.safe_state()
        self.db.log("daemon_start", f"rig safe state at start: {said}")
        notes = [said]
        for job in self.db.jobs(("running", "interrupted")):
            note = self._recover_job(job)
            self.db.log("recovery", note, job["id"])
            log.info("%s", note)
            notes.append(note)
        self._refresh_queue_info()
        return notes

    def _recover_job(self, job: dict[str, Any]) -> str:
        from rig.engine.resume import resume_sources
        from rig.engine.session import RunPaths, resume_plan_args
        from rig.protocol import loads_protocol
        from rig.storage import Journal

        jid = job["id"]
        if not job.get("run_file"):
            self.db.update(jid, status="queued", resume=0, reason="requeued after a restart "
                           "(the run had not started)")
            return f"job {jid}: no run had started; queued again"
        paths = RunPaths.of(job["run_file"])
        if not paths.journal.exists():
            self.db.update(jid, status="queued", resume=0, run_file=None,
                           reason="requeued after a restart (no journal: nothing recorded)")
            return f"job {jid}: its run had recorded nothing; queued again from the start"
        try:
            started = resume_plan_args(paths)
        except ConfigError as exc:
            if "already complete" in str(exc):
                self.db.update(jid, status="done", ended=time.time(),
                               reason="every unit ran (found complete at restart)")
                return f"job {jid}: the run was complete"
            self.db.update(jid, status="faulted", ended=time.time(), reason=str(exc))
            return f"job {jid}: cannot resume: {exc}"
        try:
            # Only text the journal vouches for (sha256) is parsed in the daemon: the
            # original if unchanged, else the run file's copy.
            src = resume_sources(paths)
            plan = loads_protocol(src.protocol_text, src.protocol_path,
                                  seed=started.get("seed"), rig=self.rig.validation)
            decision, why = recovery_decision(plan)
        except RigError as exc:
            decision, why = "wait", f"the protocol no longer loads ({exc})"
        done = len(Journal(paths.journal).done())
        # Recorded in the run's own journal before anything can move ("wall" is left out
        # on purpose: the engine measures the rig's idle time from the journal's walls).
        Journal(paths.journal).append({"event": "daemon_recovery", "decision": decision,
                                       "why": why, "job": jid, "at": time.time()})
        if decision == "resume":
            self.db.update(jid, status="queued", resume=1,
                           reason=f"interrupted; resumes first ({why})")
        else:
            self.db.update(jid, status="waiting", resume=1,
                           reason=f"interrupted; waits for `rig resume` ({why})")
        return (f"job {jid}: run {paths.run_file.name} interrupted with {done} units "
                f"finished: {decision} ({why})")

    # ---- requests ------------------------------------------------------------------
    def validate(self, protocol: Path, seed: int | None = None) -> Any:
        """What the queue keeps of the protocol (`rig.daemon.validation.Checked`), or
        `rig.protocol.ProtocolError` with every file:line problem. The parse runs in a
        child process bounded in time and memory, never in the daemon: a runaway one
        (an exploding unit expression, a huge expansion) cannot stall the run or the API.
        """
        validator = self.validator
        if validator is None:  # the service gives one with its limits; else the defaults
            from rig.daemon.validation import Validator

            with self._wake:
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

    def pause(self) -> str:
        self._set_held(True)
        if self.engine is not None:
            self.engine.request_pause()
            msg = f"job {self.job_id} pauses at its next unit boundary; the queue is held"
        else:
            msg = "the queue is held: no job starts until resume"
        self.db.log("pause", msg, self.job_id)
        self._changed()
        return msg

    def resume(self) -> str:
        """Release the hold: the paused job goes on, waiting runs are queued to resume."""
        self._set_held(False)
        woken = [j["id"] for j in self.db.jobs(("waiting",))]
        for jid in woken:
            self.db.transition(jid, ("waiting",), status="queued", reason="resumed")
        if self.engine is not None:
            self.engine.request_resume()
        parts = ["the queue runs"]
        if self.engine is not None:
            parts.append(f"job {self.job_id} resumes")
        if woken:
            parts.append("interrupted run(s) of job " + ", ".join(map(str, woken))
                         + " resume")
        if self.fault:
            parts.append(f"but job {self.fault} faulted and stopped the queue: `clear` it")
        msg = "; ".join(parts)
        self.db.log("resume", msg, self.job_id)
        self._changed()
        return msg

    def resume_job(self, job_id: int) -> dict[str, Any]:
        """Queue an interrupted, aborted or faulted job's run to continue where it stopped."""
        job = self._job(job_id)
        if job["status"] not in ("waiting", "aborted", "faulted") or not job.get("run_file"):
            raise Refused(f"job {job_id} is {job['status']}: only a waiting, aborted or "
                          "faulted job with a run file can be resumed")
        self.db.update(job_id, status="queued", resume=1, reason="resume requested")
        self.db.log("resume", f"job {job_id} queued to resume its run", job_id)
        self._changed()
        return self._job(job_id)

    def abort(self, reason: str) -> str:
        if self.engine is None:
            raise Refused("no job is running: nothing to abort (cancel a queued job with "
                          "`rig cancel JOB`)")
        self._abort_reason = reason
        self._set_held(True)
        self.engine.request_abort(reason)
        self._confirmed.set()
        msg = f"job {self.job_id} aborts ({reason}); the queue is held until resume"
        self.db.log("abort", msg, self.job_id)
        self._changed()
        return msg

    def cancel(self, job_id: int) -> dict[str, Any]:
        job = self._job(job_id)
        if job["status"] == "running":
            raise Refused(f"job {job_id} is running: abort it with `rig abort`")
        if not self.db.transition(job_id, ("queued", "waiting"), status="cancelled",
                                  ended=time.time(), reason="cancelled"):
            raise Refused(f"job {job_id} is {job['status']}: only a queued or waiting job "
                          "can be cancelled")
        self.db.log("cancel", f"job {job_id} cancelled", job_id)
        self._changed()
        return self._job(job_id)

    def confirm(self, prompt_id: int | None = None) -> str:
        p = self.prompt
        if p is None:
            raise Refused("no operator step is waiting for a confirmation")
        if prompt_id is not None and prompt_id != p["id"]:
            raise Refused(f"prompt {prompt_id} is not the one waiting (that is {p['id']}: "
                          f"{p['message']!r})")
        self._confirmed.set()
        msg = f"operator confirmed: {p['message']}"
        self.db.log("confirm", msg, self.job_id)
        return msg

    def clear(self) -> str:
        if not self.fault:
            raise Refused("no fault holds the queue")
        msg = f"fault of job {self.fault} cleared; the queue goes on"
        self.fault = None
        self.db.set_setting("queue_fault", "")
        self.db.log("clear", msg)
        self._changed()
        return msg

    def _job(self, job_id: int) -> dict[str, Any]:
        job = self.db.job(job_id)
        if job is None:
            raise UnknownJob(f"no job {job_id}")
        return job

    def _set_held(self, held: bool) -> None:
        self.held = held
        self.db.set_setting("held", "1" if held else "0")

    def _changed(self) -> None:
        self._refresh_queue_info()
        with self._wake:
            self._wake.notify_all()
        self.bus.publish("status", self.status())

    def _refresh_queue_info(self) -> None:
        # what status needs from the database, read when something changed rather than
        # at every status request (those must stay fast while the engine acquires)
        self._queue_info = {
            "job": self.db.job(self.job_id) if self.job_id is not None else None,
            "queued": len(self.db.jobs(("queued",))),
            "waiting": len(self.db.jobs(("waiting",))),
        }

    # ---- status --------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        eng = self.engine
        progress = asdict(eng.progress) if eng is not None else None
        if progress is not None:
            progress["last_accel_rms_m_s2"] = self._accel_rms
        info = self._queue_info
        queue_state = "faulted" if self.fault else "held" if self.held else "running"
        return {
            "state": str(eng.state.value) if eng is not None else "idle",
            "queue_state": queue_state,
            "held": self.held,
            "fault_job": int(self.fault) if self.fault else None,
            "on_failure": self.on_failure,
            "job": info["job"],
            "progress": progress,
            "prompt": self.prompt,
            "queued": info["queued"],
            "waiting": info["waiting"],
            "recent_faults": list(self._faults),  # of the current run
        }

    # ---- the thread ----------------------------------------------------------------
    def _loop(self) -> None:
        while True:
            with self._wake:
                job = None
                while self._stopping is None:
                    if not self.held and not self.fault:
                        job = self.db.next_queued()
                        if job is not None:
                            break
                    self._wake.wait(1.0)
            if self._stopping is not None or job is None:
                return
            try:
                self._run(job)
            except Exception:  # the worker must outlive any one job
                log.exception("job %s failed in the daemon", job["id"])
                self.db.update(job["id"], status="faulted", ended=time.time(),
                               reason="daemon error (see its log)")
                self._failed(job["id"])
            finally:
                self.engine, self.job_id, self.prompt = None, None, None
                self._changed()

    def _run(self, job: dict[str, Any]) -> None:
        from rig.daemon.validation import read_checked
        from rig.engine.resume import resume_sources
        from rig.engine.session import RunPaths, new_run_paths, run_plan
        from rig.protocol import loads_protocol

        jid = job["id"]
        self.job_id = jid
        self._abort_reason = None
        self.db.update(jid, status="running", started=time.time(), reason="")
        self.bus.clear_run()
        self._faults.clear()
        self._changed()
        resume = bool(job["resume"]) and bool(job.get("run_file"))
        opts = job["options"]
        try:
            if resume:
                paths = RunPaths.of(job["run_file"])
                src = resume_sources(paths)  # the originals, or the run file's copies
                for note in src.notes:
                    self.db.log("resume", f"job {jid}: {note}", jid)
                plan = loads_protocol(src.protocol_text, src.protocol_path,
                                      seed=src.started.get("seed"), rig=self.rig.validation)
            else:
                # Parsed here only if it is the text the bounded validation accepted.
                path = Path(job["protocol"])
                text = read_checked(path, job["sha256"])
                plan = loads_protocol(text, path, seed=opts.get("seed"),
                                      rig=self.rig.validation)
                paths = new_run_paths(self.runs_dir, plan.name)
                # the run file is known to the queue before the run can move anything
                self.db.update(jid, run_file=str(paths.run_file))
                self._refresh_queue_info()
            self.db.log("start", f"job {jid} {'resumes' if resume else 'starts'}: "
                        f"{plan.name} -> {paths.run_file}", jid)
            outcome = run_plan(plan, self.rig.config, paths, resume=resume,
                               operator=self._operator, mount=self.rig.mount,
                               restore_world=self.rig.restore_world,
                               listener=self._listener, engine_hook=self._hook,
                               extra={"sim": self.rig.sim_flag, "sim_seed": self.rig.sim_seed,
                                      "daemon_job": jid})
        except RigError as exc:
            self.db.update(jid, status="faulted", ended=time.time(), reason=str(exc))
            self.db.log("fault", f"job {jid}: {exc}", jid)
            self._failed(jid)
            return
        status = outcome.status
        fields: dict[str, Any] = {"ended": time.time(), "reason": outcome.reason,
                                  "exit_code": outcome.exit_code, "counts": outcome.counts}
        if status == "interrupted":
            if self._stopping is not None:
                status = "interrupted"  # the next start decides, as after a crash
            elif self._abort_reason is not None:
                status = "aborted"
            else:
                status = "waiting"
            fields["resume"] = 1
        self.db.update(jid, status=status, **fields)
        self.db.log("end", f"job {jid} {status}: {outcome.reason}", jid)
        if status == "faulted":
            self._failed(jid)

    def _failed(self, jid: int) -> None:
        if self.on_failure == "stop":
            self.fault = str(jid)
            self.db.set_setting("queue_fault", str(jid))
            self.db.log("queue", f"job {jid} failed: the queue stops (failure policy "
                        "'stop'); `rig` clear to go on", jid)

    # ---- engine hooks --------------------------------------------------------------
    def _hook(self, engine: Any) -> None:
        self.engine = engine
        if self.held:  # paused before the run reached its first unit
            engine.request_pause()
        if self._stopping is not None:
            engine.request_abort(self._stopping)
        self._tap(engine)
        self._changed()

    def _tap(self, engine: Any) -> None:
        # The dashboard's accelerometer rms and each pull's mean force, from the blocks
        # the engine hands on (snapshots included).
        def on_block(name: str, block: Any) -> None:
            acc = getattr(block, "accel", None)
            if acc is not None and getattr(acc.values, "size", 0):
                self._accel_rms = float(acc.rms)
            if name == "pull" and block.force is not None and block.force.size:
                self._pull_forces.append(float(block.force.mean()))

        engine.add_block_listener(on_block)

    def _operator(self, message: str) -> None:
        """Blocks the engine's thread until `confirm` (or abort, or the daemon stops)."""
        from rig.engine.executor import Interrupted

        self._prompt_n += 1
        self._confirmed.clear()
        eng = self.engine
        # What the instruments confirmed before anyone reaches into the cell.
        safety = eng.progress.safety if eng is not None else None
        self.prompt = {"id": self._prompt_n, "message": message, "job": self.job_id,
                       "since": time.time(), "safety": safety}
        self.db.log("operator", f"waiting for the operator: {message} (rig confirm)",
                    self.job_id)
        self._changed()
        try:
            while not self._confirmed.wait(0.5):
                pass
        finally:
            self.prompt = None
            self._changed()
        reason = self._stopping or self._abort_reason
        if reason is not None:
            raise Interrupted(reason)

    def _listener(self, kind: str, message: str, data: dict[str, Any]) -> None:
        if kind == "unit_start":
            self._pull_forces = []
            self._unit = {"id": data.get("unit_id")}
        elif kind == "unit_end" and str(data.get("status")) == "done":
            self._point(data)
        unconfirmed = kind in ("safe_state", "contain") and data.get("confirmed") == 0
        if kind in FAULT_KINDS or unconfirmed:
            self._faults.append({"kind": kind, "message": message, "wall": time.time()})
        if kind not in ("state", "drive"):
            self.db.log(kind, message, self.job_id)
        self.bus.publish("event", {"kind": kind, "message": message, "wall": time.time(),
                                   "job": self.job_id, "data": data})
        if kind in ("state", "unit_end", "unit_start", "suspended", "recovered"):
            self.bus.publish("status", self.status())

    def _point(self, data: dict[str, Any]) -> None:
        """One mu_eff(V) point per finished wire pull, for display (not the analysis)."""
        eng = self.engine
        forces = self._pull_forces
        if eng is None or not forces:
            return
        unit = next((u for u in eng.plan.units if u.id == data.get("unit_id")), None)
        if unit is None:
            return
        v = unit.params.get("velocity_m_s")
        if not isinstance(v, int | float):
            return
        steady = forces[len(forces) // 2:]  # leave out the start-up overshoot
        f = sum(steady) / len(steady)
        point: dict[str, Any] = {"unit_id": unit.id, "velocity_m_s": float(v), "force_n": f,
                                 "vibration": str(unit.params.get("vibration", "")),
                                 "intruder": str(unit.params.get("intruder", "wire"))}
        cell = self._cell
        if cell is not None and point["intruder"] == "wire":
            from rig.analysis.derived import pressure

            point["mu_eff"] = f / (cell.S_t * pressure(cell))
        self.bus.publish("point", point)

    def _sample_loop(self) -> None:
        """Decimation for display: one sample per tick, whatever the DAQ's rate."""
        period = 1.0 / SAMPLE_HZ
        last_t: float | None = None
        while self._stopping is None:
            time.sleep(period)
            eng = self.engine
            if eng is None:
                continue
            p = eng.progress
            if p.rig_time_s == last_t:
                continue
            last_t = p.rig_time_s
            self.bus.publish("sample", {"t_s": p.rig_time_s, "force_n": p.last_force_n,
                                        "lid_m": p.last_lid_m,
                                        "accel_rms_m_s2": self._accel_rms,
                                        "state": p.state, "units_done": p.units_done,
                                        "units_total": p.units_total,
                                        "eta_wall_s": p.eta_wall_s,
                                        "unit_label": p.unit_label})


    def _load_cell(self) -> None:
        """The analysis' cell from the rig config, for the dashboard's mu_eff points."""
        cfg = getattr(self.rig.config, "cell", None)
        if cfg is None:
            return
        from rig.analysis.derived import Cell

        self._cell = Cell(S_t=cfg.wire_surface, h=cfg.wire_depth, d=cfg.grain_diameter,
                          rho=cfg.grain_density)
