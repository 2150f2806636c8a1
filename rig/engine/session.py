"""One run from end to end: instruments from the rig config, the run file and journal,
the engine, and `resume` of an interrupted run.

Nothing here knows whether the instruments are real or simulated: ``rig run --sim``
points the rig config at the simulated rig and passes its operator hooks.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import platform
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rig.engine.executor import Instruments
from rig.engine.rigstate import RigState
from rig.engine.runner import Engine, Listener, Outcome
from rig.engine.safety import safe_state
from rig.errors import ConfigError, DiskFull, RigError, StorageError
from rig.vocabulary.plan import Plan
from rig.vocabulary.values import Intruder

if TYPE_CHECKING:  # for their types only: the rig config, the run file and journal
    from drivers.daq.config import DaqConfig
    from rig.config import RigConfig
    from rig.storage import Journal, RunLock, RunMeta

log = logging.getLogger("rig.session")

from rig.storage.journal import JOURNAL_SUFFIX  # noqa: E402


@dataclass(frozen=True)
class RunPaths:
    run_file: Path
    journal: Path
    #: The run's `rig.storage.RunLock`, when this process already holds it (a new run's
    #: reserved name); `run_plan` takes it otherwise.
    lock: RunLock | None = field(default=None, compare=False, repr=False)

    @classmethod
    def of(cls, run: str | Path) -> RunPaths:
        """From the run file, its journal, or the stem they share."""
        p = Path(run)
        name = p.name
        if name.endswith(JOURNAL_SUFFIX):
            stem = p.with_name(name[: -len(JOURNAL_SUFFIX)])
        elif p.suffix == ".h5":
            stem = p.with_suffix("")
        else:
            stem = p
        return cls(stem.with_suffix(".h5"), stem.with_name(stem.name + JOURNAL_SUFFIX))


def new_run_paths(out_dir: Path, protocol_name: str) -> RunPaths:
    """A new run's paths in ``out_dir``, the name reserved and locked for this process
    (two runs started in the same second get two names)."""
    from rig.storage import reserve_run_paths

    lock = reserve_run_paths(out_dir, protocol_name)
    return RunPaths(lock.run_file, lock.journal, lock)


@contextlib.contextmanager
def open_instruments(rig: Any) -> Iterator[Instruments]:
    """The drivers of the rig config's instruments, each the model its section names
    (`drivers.registry`) and checked against its role; closed (after the safe state)
    at exit."""
    from drivers.registry import companion_config, open_driver

    for name in ("generator", "stage", "daq"):
        if getattr(rig, name) is None:
            raise ConfigError(f"{rig.path}: the rig config has no {name} section; a run "
                              "needs the generator, the stage and the DAQ")
    drivers = {name: open_driver(name, rig.model(name), getattr(rig, name), rig=rig.path)
               for name in ("generator", "stage", "daq")}
    gen, stage, daq = drivers["generator"], drivers["stage"], drivers["daq"]
    # A second acquisition for accelerometer snapshots, when the DAQ model has one.
    snap_config = companion_config("daq", rig.model("daq"), rig.daq)
    snap = (open_driver("daq", rig.model("daq"), snap_config, rig=rig.path)
            if snap_config is not None else None)
    inst = Instruments(gen, stage, daq, snap)
    try:
        stage.open()
        inst.identities = {"generator": _plain(gen.identity()),
                           "stage": _plain(stage.identity())}
        yield inst
    finally:
        safe_state(inst.named())
        closers = [gen.close, stage.close, daq.safe_state]
        if snap is not None:
            closers.append(snap.safe_state)
        for closer in closers:
            with contextlib.suppress(Exception):
                closer()


def _plain(obj: object) -> dict[str, object]:
    if is_dataclass(obj) and not isinstance(obj, type):
        return asdict(obj)
    return {"value": str(obj)}


def _daq(rig: RigConfig) -> DaqConfig:
    if rig.daq is None:
        raise ConfigError(f"{rig.path}: the rig config has no daq section; a run needs "
                          "the generator, the stage and the DAQ")
    return rig.daq


def rig_rates(rig: RigConfig) -> dict[str, float]:
    return {role: s.rate_hz for role, s in _daq(rig).roles().items()}


def calibrations(rig: RigConfig) -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for role, s in _daq(rig).roles().items():
        out[role] = {k: v for k, v in asdict(s).items() if k != "curve"}
    return out


def _meta(plan: Plan, rig: RigConfig, paths: RunPaths, inst: Instruments,
          extra: dict[str, object]) -> RunMeta:
    from rig.storage import RunMeta
    from rig.storage.schema import Entry

    rig_text = Path(rig.path).read_text(encoding="utf-8") if rig.path else ""
    units = [{"id": u.id, "index": u.index, "label": u.label, "params": dict(u.params),
              "estimated_s": u.estimated_s} for u in plan.units]
    return RunMeta(run_id=paths.run_file.stem, protocol_name=plan.name,
                   protocol_text=plan.text, protocol_sha256=plan.sha256,
                   protocol_path=str(plan.path), rig_config_text=rig_text,
                   rig_config_path=str(rig.path), calibrations=calibrations(rig),
                   instruments=inst.identities, units=units, seed=plan.seed,
                   order=plan.order, extra={Entry.HOST: socket.gethostname(),
                                            Entry.PYTHON: platform.python_version(), **extra})


def sha256_of(path: str | Path | None) -> str:
    """The sha256 of a file's bytes ("" when there is no file)."""
    if not path:
        return ""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


@dataclass(frozen=True)
class Resumed:
    """What the journal says an earlier session of a run left behind."""

    done: set[str]  # units finished (done or skipped)
    attempts: dict[str, int]  # the highest attempt number started, per unit
    state: RigState | None  # the rig as the last unit started or ended with it
    counts: dict[str, int]  # done, skipped, retries ... over the earlier sessions
    idle_s: float  # wall seconds since the journal's last record


def resumed_from(journal: Journal, wall_clock: Callable[[], float] = time.time) -> Resumed:
    """Read what the earlier sessions of a run did from its journal."""
    records = journal.records()
    attempts: dict[str, int] = {}
    state: RigState | None = None
    counts: dict[str, int] = {}
    for r in records:
        event = r.get("event")
        if event == "unit_started":
            uid = str(r["unit"])
            attempts[uid] = max(attempts.get(uid, 0), int(r.get("attempt", 1)))
        if event == "run_end" and isinstance(r.get("counts"), dict):
            # each session's end carries the counts of every session up to it
            counts = {str(k): int(v) for k, v in r["counts"].items()}
        if "state" in r:
            try:
                state = RigState.from_json(r["state"])
            except (TypeError, ValueError, KeyError) as exc:
                raise StorageError(f"{journal.path}: a rig state record is damaged "
                                   f"({exc})") from None
    done = journal.done()
    # A session killed before its end record: count what it journalled itself.
    counts["done"] = sum(1 for r in records if r.get("event") == "unit_done"
                         and r.get("unit") != "reprepare")
    counts["skipped"] = sum(1 for r in records if r.get("event") == "unit_skipped")
    walls = [float(r["wall"]) for r in records if "wall" in r]
    idle_s = wall_clock() - max(walls) if walls else 0.0
    return Resumed(done, attempts, state, counts, idle_s)


def reconcile_attempts(run_file: Path, done: set[str]) -> list[tuple[str, int]]:
    """Before a resume: the journal decides which units are finished. An attempt the
    file calls done (or running) of a unit the journal does not call finished was cut
    off between its end in the file and its end in the journal: it is marked
    interrupted, so that every unit ends with exactly one done attempt. Returns the
    (unit id, attempt) pairs marked."""
    import h5py

    from rig.storage.schema import Attempt, Status, Units, attempt_number
    from rig.storage.superblock import clear_status

    marked: list[tuple[str, int]] = []
    clear_status(run_file)  # a killed writer's flags; nobody else writes (we hold the lock)
    with h5py.File(run_file, "r+", locking=False) as f:
        units = f.get(Units.PATH)
        for uid, group in (units.items() if units is not None else ()):
            if uid in done:
                continue
            for name, attempt in group.items():
                status = str(attempt.attrs.get(Attempt.STATUS, ""))
                if status in (Status.DONE, Status.RUNNING):
                    attempt.attrs[Attempt.STATUS] = Status.INTERRUPTED
                    attempt.attrs[Attempt.SUPERSEDED] = (
                        f"was {status!r}: the unit's end was not journalled before the "
                        "process stopped")
                    marked.append((uid, int(attempt.attrs.get(Attempt.ATTEMPT, 0)) or
                                   (attempt_number(name) or 0)))
    return marked


def run_plan(plan: Plan, rig: RigConfig, paths: RunPaths, *, resume: bool = False,
             operator: Callable[[str], None] | None = None,
             mount: Callable[[Intruder], None] | None = None,
             listener: Listener | None = None,
             engine_hook: Callable[[Engine], None] | None = None,
             extra: dict[str, object] | None = None,
             wall_clock: Callable[[], float] = time.time,
             restore_world: Callable[[RigState], None] | None = None) -> Outcome:
    """Run (or continue) ``plan`` on the rig of ``rig``, recording into ``paths``.

    ``restore_world(state)``: on resume, make the world match the recorded rig state
    (the simulated rig is a new one; real instruments keep theirs).
    """
    from rig.storage import RunLock

    lock = paths.lock if paths.lock is not None and paths.lock.held else None
    if lock is None:  # one writer per run: refused here (RunLocked) before anything else
        lock = RunLock.acquire(paths.run_file)
    try:
        return _run_locked(plan, rig, paths, resume, operator, mount, listener, engine_hook,
                           extra, wall_clock, restore_world)
    finally:
        lock.release()


def _run_locked(plan: Plan, rig: RigConfig, paths: RunPaths, resume: bool,
                operator: Callable[[str], None] | None,
                mount: Callable[[Intruder], None] | None, listener: Listener | None,
                engine_hook: Callable[[Engine], None] | None, extra: dict[str, object] | None,
                wall_clock: Callable[[], float],
                restore_world: Callable[[RigState], None] | None) -> Outcome:
    from rig.storage import Journal, RunFile, check_space

    journal = Journal(paths.journal)
    if resume:
        journal.check_run(paths.run_file)  # a journal copied from another run: refused
    before = resumed_from(journal, wall_clock) if resume else None
    remaining = sum(u.estimated_bytes for u in plan.units
                    if before is None or u.id not in before.done)
    space = check_space(paths.run_file.parent, remaining)
    if space.verdict == "refuse":
        raise DiskFull(f"not started: {space.message}")
    if space.verdict == "warn":
        log.warning("%s", space.message)
    with open_instruments(rig) as inst:
        if resume:
            assert before is not None
            superseded = reconcile_attempts(paths.run_file, before.done)
            run = RunFile.reopen(paths.run_file)
            for uid, attempt in superseded:
                run.event("superseded", f"{uid} attempt {attempt} ended before its end was "
                          "journalled: it runs again", t_s=float("nan"), unit_id=uid,
                          attempt=attempt)
        else:
            run = RunFile.create(paths.run_file, _meta(plan, rig, paths, inst, extra or {}))
        if space.verdict == "warn":
            run.event("space", space.message, t_s=float("nan"))
        journal.append({"event": "run_resumed" if resume else "run_started",
                        "run_id": paths.run_file.stem,
                        "run_file": str(paths.run_file.resolve()),
                        "protocol": str(Path(plan.path).resolve()), "sha256": plan.sha256,
                        "seed": plan.seed, "rig": str(Path(rig.path).resolve()),
                        "rig_sha256": sha256_of(rig.path), "wall": time.time(),
                        "units_required": True, **(extra or {})})
        generator, stage = rig.generator, rig.stage
        assert generator is not None and stage is not None  # open_instruments checked
        engine = Engine(plan, inst, run, journal, rates=rig_rates(rig),
                        max_drive_vpp=generator.max_drive_vpp,
                        frequency_hz=generator.frequency,
                        force_limit_n=rig.cell.force_limit,
                        return_velocity_m_s=stage.max_velocity_m_s, operator=operator,
                        mount=mount, listener=listener,
                        skip=before.done if before else (),
                        attempts=before.attempts if before else None,
                        restore=before.state if before else None,
                        prior_counts=before.counts if before else None)
        if before is not None:
            if before.state is not None and restore_world is not None:
                restore_world(before.state)
            _reprepare(engine, plan, before.idle_s)
        if engine_hook is not None:
            engine_hook(engine)
        outcome = Outcome("faulted", "not started", 1)
        try:
            outcome = engine.run()
        finally:
            try:
                run.close(outcome.status, outcome.reason, outcome.counts)
            except RigError as exc:  # e.g. a full disk: the last flush is what is on disk
                log.error("could not close %s cleanly: %s", paths.run_file, exc)
    return outcome


def _reprepare(engine: Engine, plan: Plan, idle_s: float) -> None:
    """After a long idle, run the protocol's preparation again before going on."""
    policy = getattr(plan, "resume", None)
    limit = getattr(policy, "reprepare_after_idle_s", None)
    if limit is None or idle_s <= limit:
        return
    step = getattr(policy, "prepare", None)
    if step is None:
        raise RigError(f"{plan.path}: the resume policy asks for a new preparation after "
                       f"{limit:g} s idle but names no prepare step")
    from rig.vocabulary.plan import Unit

    unit = Unit(id="reprepare", index=-1, label="preparation again after an idle rig",
                params={"idle_s": idle_s}, steps=(step,), estimated_s=step.duration_s)
    engine.prepend_reprepare(unit, idle_s)


def resume_plan_args(paths: RunPaths) -> dict[str, Any]:
    """What the journal says about the run: protocol path, seed, rig config, extras
    (see `rig.engine.resume.run_started` for the errors)."""
    from rig.engine.resume import run_started

    return run_started(paths)
