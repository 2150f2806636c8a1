"""The engine: runs a plan's units on the instruments, journalled, recorded, safe.

One `Engine` runs one run: units in the plan's order, each a fresh attempt from its
first step; pause and resume between units only; faults handled by the protocol's
policy (suspend until the condition clears, retry, skip the unit, abort); the safe
state on every way out. Each unit's start and end go to the journal (fsynced) before
anything else happens, so ``rig resume`` knows exactly which units are finished.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.roles import Block
from rig.engine.executor import Executor, Instruments, Interrupted
from rig.engine.faults import RunFaulted, action_for
from rig.engine.interlocks import Interlocks, InterlockTrip, Limits
from rig.engine.rigstate import RigState
from rig.engine.safety import SafeCheck, safe_state
from rig.engine.states import State, StateMachine
from rig.engine.vibration import DriveResolver
from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_FAULTED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    DiskFull,
    RigError,
    StorageError,
)
from rig.steps.registry import commands_of
from rig.storage.schema import Status, Summary
from rig.vocabulary.faults import clears_at_once, doubts_instruments, kind_of
from rig.vocabulary.plan import Plan, Step, Unit
from rig.vocabulary.values import Intruder

if TYPE_CHECKING:  # the run file and journal, for their types only
    from rig.storage import Journal, RunFile
    from rig.storage.runfile import UnitWriter

#: ``listener(kind, message, data)``: every event of the run, as it is recorded.
Listener = Callable[[str, str, dict[str, Any]], None]

log = logging.getLogger("rig.engine")

EXIT_DONE = EXIT_OK
MAX_SUSPENSIONS_PER_UNIT = 5
MAX_SUSPEND_S = 3600.0  # wall or DAQ seconds a suspension may last before it aborts
SUSPEND_POLL_S = 10.0  # DAQ seconds between checks of a suspended condition
WALL_BACKOFF_S = (0.05, 0.2, 1.0, 5.0, 30.0)  # when the DAQ itself is gone


@dataclass
class Outcome:
    status: str  # done | faulted | interrupted | aborted
    reason: str
    exit_code: int
    counts: dict[str, int] = field(default_factory=dict)  # over every session of the run
    #: The safe state at the end, as the instruments answered.
    safety: list[SafeCheck] = field(default_factory=list)

    @property
    def unsafe(self) -> list[SafeCheck]:
        return [c for c in self.safety if not c.confirmed]


@dataclass
class Progress:
    """What a display or the daemon shows; updated by the engine as it goes."""

    state: str = State.IDLE.value
    unit_id: str | None = None
    unit_label: str = ""
    units_done: int = 0
    units_total: int = 0
    rig_time_s: float = 0.0
    remaining_rig_s: float = 0.0
    eta_wall_s: float | None = None
    last_force_n: float | None = None
    last_lid_m: float | None = None
    last_accel_rms_m_s2: float | None = None
    last_pull_force_n: float | None = None  # mean over the second half of the last pull
    last_pull_unit_id: str | None = None  # the unit whose pull gave last_pull_force_n
    suspended: str | None = None
    #: While a person is asked to act: what the instruments confirmed (drive off, stage
    #: at rest), shown beside the prompt.
    safety: str | None = None
    #: Instruments that could not be confirmed safe at the last safe state, each with
    #: what it last reported; empty when every one was confirmed.
    unsafe: list[str] = field(default_factory=list)


class Engine:
    """Runs ``plan`` against ``instruments``, writing to ``run`` and ``journal``."""

    def __init__(self, plan: Plan, instruments: Instruments, run: RunFile, journal: Journal, *,
                 rates: dict[str, float], max_drive_vpp: float, frequency_hz: float,
                 force_limit_n: float | None, return_velocity_m_s: float = 5e-3,
                 operator: Callable[[str], None] | None = None,
                 mount: Callable[[Intruder], None] | None = None,
                 listener: Listener | None = None,
                 skip: Iterable[str] = (), attempts: dict[str, int] | None = None,
                 restore: RigState | None = None,
                 prior_counts: dict[str, int] | None = None) -> None:
        self.plan = plan
        self.inst = instruments
        self.run_file = run
        self.journal = journal
        self.listener = listener
        self.progress = Progress(units_total=len(plan.units))
        self.machine = StateMachine(self._on_transition)
        self._abort: str | None = None
        self._pause = threading.Event()
        self._resume = threading.Event()
        self._wake = threading.Event()  # set by an abort: cuts every wall-clock wait short
        self._skip = set(skip)
        self._attempts = dict(attempts or {})
        self.counts = {"done": 0, "skipped": 0, "retries": 0, "suspensions": 0, "trips": 0}
        for k, v in (prior_counts or {}).items():  # earlier sessions of a resumed run
            self.counts[k] = self.counts.get(k, 0) + int(v)
        self._restore = restore
        self._events_lost: str | None = None  # why the run file takes no more events
        self.limits = _limits(plan, force_limit_n)
        self.drive = DriveResolver(instruments.generator, max_drive_vpp, frequency_hz,
                                   self.event)
        self.executor = Executor(instruments, rates, Interlocks(self.limits), self.drive,
                                 events=self.event, should_stop=lambda: self._abort,
                                 operator=operator, mount=mount,
                                 return_velocity_m_s=return_velocity_m_s,
                                 on_safety=self._on_safety)
        self.executor.blocks.add(self._on_block)  # the progress first, then the others
        self._preface: list[Unit] = []
        self._wall0 = time.monotonic()
        self._rig0 = 0.0

    # ---- control (thread safe: called from signal handlers or the daemon) ---------
    # Each request is checked against the state machine and recorded in one step
    # (`StateMachine.if_live`): True when the run will honour it, False when the run has
    # already ended (the request then changes nothing).
    def request_abort(self, reason: str) -> bool:
        def act() -> None:
            self._abort = self._abort or reason
            self._resume.set()
            self._wake.set()

        return self.machine.if_live(act)

    def request_pause(self) -> bool:
        return self.machine.if_live(self._pause.set)

    def should_stop(self) -> str | None:
        """The reason of a requested abort, or None (for waits outside the engine)."""
        return self._abort

    def request_resume(self) -> bool:
        def act() -> None:
            self._pause.clear()
            self._resume.set()

        return self.machine.if_live(act)

    def prepend_reprepare(self, unit: Unit, idle_s: float) -> None:
        """Run ``unit`` (a preparation) again before the first unit not done."""
        self._preface.append(unit)
        self._reprepare_idle_s = idle_s

    @property
    def state(self) -> State:
        return self.machine.state

    # ---- events --------------------------------------------------------------------
    def event(self, kind: str, message: str, /, *, t_s: float | None = None,
              unit_id: str | None = None, **data: object) -> None:
        t = self.executor.t_s if t_s is None and hasattr(self, "executor") else (t_s or 0.0)
        uid = unit_id if unit_id is not None else self.progress.unit_id
        if self._events_lost is None:
            try:
                self.run_file.event(kind, message, t_s=t, unit_id=uid, **data)
            except Exception as exc:  # the log must not stop the run; say so once
                self._events_lost = str(exc)
                log.error("events are no longer recorded in the run file (from %s on): %s",
                          kind, exc)
        log.info("%s: %s", kind, message)
        if self.listener is not None:
            self.listener(kind, message, {"t_s": t, "unit_id": uid, **data})

    def _on_transition(self, old: State, new: State, event: str) -> None:
        self.progress.state = new.value
        if hasattr(self, "executor"):
            self.event("state", f"{old.value} -> {new.value} ({event})", old=old.value,
                       new=new.value)

    def add_block_listener(self, listener: Callable[[str, Block], None]) -> None:
        """``listener(step name, block)`` for every DAQ block and snapshot of the run (in
        the engine's thread: it must be quick and must not raise). See
        `rig.engine.blocks.BlockListeners`."""
        self.executor.blocks.add(listener)

    def _on_safety(self, confirmed: str | None) -> None:
        self.progress.safety = confirmed

    def _on_block(self, name: str, block: Block) -> None:
        """The progress a display shows, from every block (a snapshot carries only the
        accelerometer); the run file flushed about once a wall second."""
        p = self.progress
        if block.accel is not None and block.accel.values.size:
            p.last_accel_rms_m_s2 = block.accel.rms
        if block.force is not None and block.force.size:
            p.last_force_n = float(np.mean(block.force))
        if block.lid is not None and block.lid.size:
            p.last_lid_m = float(np.mean(block.lid))
        p.rig_time_s = self.executor.t_s
        self.run_file.maybe_flush()

    # ---- the run -------------------------------------------------------------------
    def run(self) -> Outcome:
        units = [u for u in self.plan.units if u.id not in self._skip]
        self.progress.units_done = len(self.plan.units) - len(units)
        self.machine.fire("start")
        outcome: Outcome
        try:
            self._configure_by_policy()
            for unit in self._preface:
                self.event("reprepare", f"the rig sat idle {self._reprepare_idle_s:.0f} s: "
                           f"preparing again with {unit.id}", idle_s=self._reprepare_idle_s)
                self._run_unit(unit, count=False)
            for unit in units:
                self._boundary()
                self._run_unit(unit)
            self.machine.fire("finish")
            outcome = Outcome("done", "every unit ran", EXIT_DONE)
        except Interrupted as exc:
            self.machine.fire("abort")
            outcome = Outcome("interrupted", str(exc), EXIT_INTERRUPTED)
        except RunFaulted as exc:
            self.machine.fire("fault")
            outcome = Outcome("faulted", f"{exc.kind}: {exc}",
                              EXIT_ENVIRONMENT if exc.kind == "disk_full" else EXIT_FAULTED)
        except DiskFull as exc:  # outside a unit: the journal or the run file's own writes
            self._trip(exc, "between units: ")  # recorded like a fault in a unit
            self.machine.fire_if("fault")
            outcome = Outcome("faulted", f"disk_full: {exc}", EXIT_ENVIRONMENT)
        except KeyboardInterrupt:
            self.machine.fire("abort")
            outcome = Outcome("interrupted", "keyboard interrupt", EXIT_INTERRUPTED)
        except BaseException as exc:
            self.machine.fire_if("fault")
            outcome = Outcome("faulted", f"{type(exc).__name__}: {exc}", EXIT_FAULTED)
            log.error("the run failed on an unexpected error (a bug): %s; the details are "
                      "in %s", outcome.reason, crash_report(exc))
        finally:
            checks = self.safe_state()
        if self.machine.state is State.ABORTING:
            self.machine.fire("faulted" if outcome.status == "faulted" else "stopped")
        outcome.safety = checks
        self._record_safety(checks, final=True)
        outcome.counts = dict(self.counts)
        try:
            self.journal.append({"event": "run_end", "status": outcome.status,
                                 "reason": outcome.reason, "wall": time.time(),
                                 "t_s": self.executor.t_s, "counts": outcome.counts,
                                 "unsafe": [c.line() for c in outcome.unsafe]})
        except RigError as exc:  # a full disk: the run file says it, the caller too
            log.error("could not journal the end of the run: %s", exc)
        return outcome

    def safe_state(self) -> list[SafeCheck]:
        """Every instrument safe, in parallel, within about 1.5 s of wall time; what
        each one confirmed. The engine forgets what it had set (the outputs are off)."""
        checks = safe_state(self.inst.named(), last_reported=self._last_reported)
        self.drive.forget()
        self.executor.forget_daq()
        self.progress.unsafe = [c.line() for c in checks if not c.confirmed]
        return checks

    def _last_reported(self, name: str) -> str | None:
        if name == "generator":
            rb = self.drive.readback
            if rb is None:
                return None
            on = any(ch.output_on for ch in rb.channels)
            when = (time.strftime("%H:%M:%S", time.localtime(self.drive.readback_wall))
                    if self.drive.readback_wall else "?")
            return (f"outputs {'ON' if on else 'off'} at {rb.amplitude_vpp:.4g} Vpp, "
                    f"{rb.frequency:g} Hz (read back at {when})")
        if name == "stage" and self.executor.last_position_m is not None:
            return f"at {self.executor.last_position_m * 1e3:.3f} mm"
        return None

    def _record_safety(self, checks: list[SafeCheck], *, final: bool) -> None:
        """One event per instrument as it answered; then, at the end of the run, one
        summary that says what was confirmed (never what was only intended)."""
        for check in checks:
            self.event("safe_state" if final else "contain", check.line(),
                       instrument=check.instrument, confirmed=int(check.confirmed))
        if not final:
            return
        bad = [c.instrument for c in checks if not c.confirmed]
        if bad:
            self.event("safe_state", f"rig NOT confirmed safe: {', '.join(bad)} did not "
                       "confirm; check them before touching the cell",
                       unconfirmed=",".join(bad))
        else:
            self.event("safe_state", "rig safe, each instrument confirmed: "
                       + "; ".join(f"{c.instrument} {c.detail}" for c in checks))

    def _trip(self, exc: BaseException, where: str, **data: Any) -> tuple[str, str]:
        """A fault: its kind, the protocol's action for it, counted and recorded."""
        kind = kind_of(exc)
        action = action_for(self.plan.on_fault, kind)
        self.counts["trips"] += 1
        self.event("fault", f"{kind} {where}{exc}; policy: {action}" if where else
                   f"{kind}: {exc}; policy: {action}", fault=kind, action=action, **data)
        return kind, action

    def _configure_by_policy(self) -> None:
        """Program the generator at the start, as the protocol's policy says when an
        instrument does not answer then (a lost link suspends like in a unit)."""
        suspensions = 0
        while True:
            try:
                self._configure()
                return
            except RigError as exc:
                kind, action = self._trip(exc, "at the start of the run: ")
                if action == "suspend" and suspensions < MAX_SUSPENSIONS_PER_UNIT:
                    suspensions += 1
                    self._record_safety(self.safe_state(), final=False)
                    self._suspend(kind, exc)
                    continue
                raise RunFaulted(kind, f"at the start of the run: {exc}") from exc

    def _configure(self) -> None:
        settings = self.drive.note_readback(self.inst.generator.configure())
        self.event("configure", "generator configured, outputs off",
                   frequency_hz=float(getattr(settings, "frequency", math.nan)))

    def _boundary(self) -> None:
        """Between units: honour an abort, or a pause until resumed."""
        if self._abort:
            raise Interrupted(self._abort)
        if not self._pause.is_set():
            return
        self.machine.fire("pause")
        self.executor.end_unit()
        self.event("paused", "paused at a unit boundary")
        while self._pause.is_set() and not self._abort:
            self._resume.wait(0.5)
            self._resume.clear()
        if self._abort:
            raise Interrupted(self._abort)
        self.machine.fire("resume")
        self.event("resumed", "resumed")

    def _run_unit(self, unit: Unit, *, count: bool = True) -> None:
        suspensions = 0
        while True:
            attempt = self._attempts.get(unit.id, 0) + 1
            self._attempts[unit.id] = attempt
            self.progress.unit_id, self.progress.unit_label = unit.id, unit.label
            self._update_eta(unit)
            state = self.executor.rig_state()
            self.journal.append({"event": "unit_started", "unit": unit.id,
                                 "attempt": attempt, "wall": time.time(),
                                 "t_s": self.executor.t_s, "state": state.to_json()})
            writer = self.run_file.unit(unit.id, {**unit.params, "label": unit.label,
                                                  "attempt": attempt},
                                        label=unit.label, index=unit.index)
            self.executor.begin_unit(writer)
            self.event("unit_start", f"{unit.id} attempt {attempt}: {unit.label}",
                       attempt=attempt, index=unit.index)
            self.event("rig_state", f"the unit starts with {state.describe()}",
                       **state.to_json())
            try:
                if self._restore is not None:
                    self.executor.restore(self._restore)
                    self._restore = None
                for step in unit.steps:
                    self._run_step(step)
                self.executor.end_unit()
            except Interrupted:
                self._end_unit(unit, writer, "interrupted", attempt)
                self._journal_end(unit, "interrupted", attempt, None)
                raise
            except (RigError, OSError) as exc:
                kind, action = self._trip(exc, "", attempt=attempt)
                self._end_unit(unit, writer, f"{Status.FAILED}{kind}", attempt)
                self._journal_end(unit, "failed", attempt, kind)
                self._contain(kind)
                if action == "suspend" and suspensions < MAX_SUSPENSIONS_PER_UNIT:
                    suspensions += 1
                    self._suspend(kind, exc)
                    continue
                retries = self.plan.on_fault.max_retries
                if action == "retry" and attempt - 1 < retries:
                    self.counts["retries"] += 1
                    self.event("retry", f"retrying {unit.id}", attempt=attempt + 1)
                    continue
                if action in ("skip_unit", "retry", "suspend"):
                    self.counts["skipped"] += 1
                    self.event("skip", f"unit {unit.id} skipped after {kind}", fault=kind)
                    if count:
                        self._journal_end(unit, "skipped", attempt, kind)
                        self.progress.units_done += 1
                    return
                raise RunFaulted(kind, str(exc)) from exc
            self._end_unit(unit, writer, "done", attempt)
            if count:
                self._journal_end(unit, "done", attempt, None)
                self.counts["done"] += 1
                self.progress.units_done += 1
            return

    def _run_step(self, step: Step) -> None:
        gen = commands_of(step)
        result: object = None
        try:
            while True:
                cmd = gen.send(result)
                result = self.executor.execute(cmd)
        except StopIteration:
            return

    def _end_unit(self, unit: Unit, writer: UnitWriter, status: str, attempt: int) -> None:
        try:
            writer.end(status, {**self.executor.attrs, Summary.T_END_S: self.executor.t_s})
        except StorageError:
            if status == "done":  # never journal done what the file could not record
                raise
            log.error("could not close the record of %s: the fault in flight says why",
                      unit.id)
        except Exception as exc:
            log.error("could not close the record of %s: %s", unit.id, exc)
        late = self.executor.attrs.get(Summary.LATE_MEAN_FORCE)
        if status == "done" and late is not None:
            self.progress.last_pull_force_n = float(late)
            self.progress.last_pull_unit_id = unit.id
        message = f"{unit.id} attempt {attempt}: {status}"
        if late is None:
            self.event("unit_end", message, status=status)
        else:
            self.event("unit_end", message, status=status, late_mean_force_n=float(late))

    def _journal_end(self, unit: Unit, status: str, attempt: int, kind: str | None) -> None:
        self.journal.append({"event": f"unit_{status}", "unit": unit.id, "attempt": attempt,
                             "fault": kind, "wall": time.time(), "t_s": self.executor.t_s,
                             "state": self.executor.rig_state().to_json()})

    def _contain(self, kind: str) -> None:
        """Right after a fault: stage stopped; after a lost link or an instrument's own
        fault, everything safe (each answer recorded)."""
        ex = self.executor
        try:
            self.inst.stage.stop()
        except Exception as exc:
            self.event("contain", f"stopping the stage failed: {exc}")
        try:
            ex.end_unit()
        except Exception:
            ex.forget_daq()
            self.inst.daq.safe_state()
        if doubts_instruments(kind):
            self._record_safety(self.safe_state(), final=False)

    # ---- suspension ----------------------------------------------------------------
    def _suspend(self, kind: str, exc: BaseException) -> None:
        self.counts["suspensions"] += 1
        self.machine.fire("suspend")
        self.progress.suspended = kind
        self.event("suspended", f"suspended on {kind}: {exc}", fault=kind)
        settle = self.limits.settle_s
        waited = 0.0
        backoff = 0
        clear_since: float | None = None
        while True:
            if self._abort:
                raise Interrupted(self._abort)  # run() moves suspended -> aborting
            try:
                ok, spent = self._probe(kind)
            except InterlockTrip:
                ok, spent = False, SUSPEND_POLL_S
            except RigError as down:  # an instrument still away or refusing: not yet
                delay = WALL_BACKOFF_S[min(backoff, len(WALL_BACKOFF_S) - 1)]
                backoff += 1
                # An abort ends the wait at once (SIGTERM while a link is down).
                self._wake.wait(delay)
                ok, spent = False, delay
                log.info("still suspended: %s", down)
            waited += spent
            if ok:
                clear_since = waited if clear_since is None else clear_since
                if waited - clear_since >= settle or clears_at_once(kind):
                    break
            else:
                clear_since = None
            if waited > MAX_SUSPEND_S:
                raise RunFaulted(kind, f"{kind} did not clear within {MAX_SUSPEND_S:g} s "
                                       "of suspension")
        self.progress.suspended = None
        self.machine.fire("recover")
        self.event("recovered", f"{kind} cleared after {waited:.1f} s; the unit starts again",
                   fault=kind, waited_s=waited)

    def _probe(self, kind: str) -> tuple[bool, float]:
        """Is the condition of ``kind`` gone? And the seconds the check took. A kind with
        no probe of its own clears after one poll's wait."""
        probe = {"link_lost": self._links_answer,
                 "accel_out_of_band": self._accel_in_band}.get(kind, self._one_poll)
        return probe()

    def _links_answer(self) -> tuple[bool, float]:
        """Every instrument answers again: the generator reprogrammed (outputs off until a
        step drives), the stage read, the DAQ started and stopped (raises while not)."""
        ex = self.executor
        self.drive.note_readback(self.inst.generator.configure())
        self.drive.forget()
        ex.last_position_m = float(self.inst.stage.position())
        ex.check_daq()
        return True, 0.0

    def _accel_in_band(self) -> tuple[bool, float]:
        ex = self.executor
        spent = ex.idle(SUSPEND_POLL_S)
        return ex.interlocks.accel_in_band(ex.accel_rms(), full_drive=self.drive.full,
                                           recovering=True), spent

    def _one_poll(self) -> tuple[bool, float]:
        return True, self.executor.idle(SUSPEND_POLL_S)

    def _update_eta(self, unit: Unit) -> None:
        remaining = sum(u.estimated_s for u in self.plan.units[unit.index:]
                        if u.id not in self._skip)
        self.progress.remaining_rig_s = remaining
        rig = self.executor.t_s - self._rig0
        wall = time.monotonic() - self._wall0
        self.progress.eta_wall_s = remaining * wall / rig if rig > 0 else None


def crash_report(exc: BaseException) -> str:
    """Write the traceback of an unexpected error to a file; its path (an operator sees
    one line, a developer gets the whole story)."""
    import tempfile
    import traceback

    path = Path(tempfile.gettempdir()) / f"sonorig-crash-{os.getpid()}-{int(time.time())}.txt"
    try:
        path.write_text("".join(traceback.format_exception(exc)), encoding="utf-8")
    except OSError:
        return "no file (it could not be written)"
    return str(path)


def _limits(plan: Plan, force_limit_n: float | None) -> Limits:
    il = getattr(plan, "interlocks", None)
    if il is None:
        return Limits(force_limit_n=force_limit_n)
    lo, hi = il.accel_rms_min_m_s2, il.accel_rms_max_m_s2
    band = None if lo is None and hi is None else (lo or 0.0, math.inf if hi is None else hi)
    return Limits(force_limit_n=force_limit_n, accel_band=band, lid_jump_m=il.lid_jump_m,
                  hysteresis=il.hysteresis, settle_s=il.settle_s)

