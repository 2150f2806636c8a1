"""One run from end to end: instruments from the rig config, the run file and journal,
the engine, and `resume` of an interrupted run.

Nothing here knows whether the instruments are real or simulated: ``rig run --sim``
points the rig config at the simulated rig and passes its operator hooks.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import platform
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, is_dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rig.engine.executor import Instruments
from rig.engine.runner import Engine, Outcome
from rig.errors import ConfigError, RigError

log = logging.getLogger("rig.session")

JOURNAL_SUFFIX = ".journal.jsonl"


@dataclass(frozen=True)
class RunPaths:
    run_file: Path
    journal: Path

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
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    out_dir.mkdir(parents=True, exist_ok=True)
    base = out_dir / f"{protocol_name}-{stamp}"
    k = 1
    while base.with_suffix(".h5").exists():
        k += 1
        base = out_dir / f"{protocol_name}-{stamp}-{k}"
    return RunPaths.of(base)


@contextlib.contextmanager
def open_instruments(rig: Any) -> Iterator[Instruments]:
    """The drivers of the rig config's instruments; closed (after the safe state) at exit."""
    from drivers.daq import NiDaq
    from drivers.fgen33500 import Generator33500
    from drivers.zaber import ZaberStage

    for name in ("generator", "stage", "daq"):
        if getattr(rig, name) is None:
            raise ConfigError(f"{rig.path}: the rig config has no {name} section; a run "
                              "needs the generator, the stage and the DAQ")
    gen = Generator33500(rig.generator)
    stage = ZaberStage(rig.stage)
    # The snapshot DAQ's tasks get their own names: DAQmx task names are unique, and the
    # main acquisition may hold an accelerometer task of its own at the same time.
    daq = NiDaq(rig.daq)
    snap = NiDaq(dataclasses.replace(rig.daq, task_prefix=f"{rig.daq.task_prefix}-snap"))
    inst = Instruments(gen, stage, daq, snap if rig.daq.accel is not None else None)
    try:
        stage.open()
        inst.identities = {"generator": _plain(gen.identity()),
                           "stage": _plain(stage.identity())}
        yield inst
    finally:
        inst.safe_state()
        for closer in (gen.close, stage.close, daq.safe_state, snap.safe_state):
            with contextlib.suppress(Exception):
                closer()


def _plain(obj: Any) -> dict[str, Any]:
    return asdict(obj) if is_dataclass(obj) else {"value": str(obj)}


def rig_rates(rig: Any) -> dict[str, float]:
    return {role: s.rate_hz for role, s in rig.daq.roles().items()}


def calibrations(rig: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for role, s in rig.daq.roles().items():
        out[role] = {k: v for k, v in (asdict(s) if is_dataclass(s) else {}).items()
                     if k != "curve"}
    return out


def _meta(plan: Any, rig: Any, paths: RunPaths, inst: Instruments, extra: dict[str, Any]):
    from rig.storage import RunMeta

    rig_text = Path(rig.path).read_text(encoding="utf-8") if rig.path else ""
    units = [{"id": u.id, "index": u.index, "label": u.label, "params": dict(u.params),
              "estimated_s": u.estimated_s} for u in plan.units]
    return RunMeta(run_id=paths.run_file.stem, protocol_name=plan.name,
                   protocol_text=plan.text, protocol_sha256=plan.sha256,
                   protocol_path=str(plan.path), rig_config_text=rig_text,
                   rig_config_path=str(rig.path), calibrations=calibrations(rig),
                   instruments=inst.identities, units=units, seed=plan.seed,
                   order=plan.order, extra={"host": socket.gethostname(),
                                            "python": platform.python_version(), **extra})


def run_plan(plan: Any, rig: Any, paths: RunPaths, *, resume: bool = False,
             operator: Callable[[str], None] | None = None,
             mount: Callable[[Any], None] | None = None,
             listener: Callable[[str, str, dict[str, Any]], None] | None = None,
             engine_hook: Callable[[Engine], None] | None = None,
             extra: dict[str, Any] | None = None,
             wall_clock: Callable[[], float] = time.time) -> Outcome:
    """Run (or continue) ``plan`` on the rig of ``rig``, recording into ``paths``."""
    from rig.storage import Journal, RunFile

    journal = Journal(paths.journal)
    skip: set[str] = set()
    attempts: dict[str, int] = {}
    idle_s = 0.0
    if resume:
        records = journal.records()
        skip = journal.done()
        for r in records:
            if r.get("event") == "unit_started":
                attempts[str(r["unit"])] = max(attempts.get(str(r["unit"]), 0),
                                               int(r.get("attempt", 1)))
        walls = [float(r["wall"]) for r in records if "wall" in r]
        idle_s = wall_clock() - max(walls) if walls else 0.0
    with open_instruments(rig) as inst:
        if resume:
            run = RunFile.reopen(paths.run_file)
        else:
            run = RunFile.create(paths.run_file, _meta(plan, rig, paths, inst, extra or {}))
        journal.append({"event": "run_resumed" if resume else "run_started",
                        "run_file": paths.run_file.name, "protocol": str(plan.path),
                        "sha256": plan.sha256, "seed": plan.seed, "rig": str(rig.path),
                        "wall": time.time(), **(extra or {})})
        engine = Engine(plan, inst, run, journal, rates=rig_rates(rig),
                        max_drive_vpp=rig.generator.max_drive_vpp,
                        frequency_hz=rig.generator.frequency,
                        force_limit_n=rig.cell.force_limit,
                        return_velocity_m_s=rig.stage.max_velocity_m_s, operator=operator,
                        mount=mount, listener=listener, skip=skip, attempts=attempts)
        if resume:
            _reprepare(engine, plan, idle_s)
        if engine_hook is not None:
            engine_hook(engine)
        outcome = Outcome("faulted", "not started", 1)
        try:
            outcome = engine.run()
        finally:
            run.close(outcome.status, outcome.reason, outcome.counts)
    return outcome


def _reprepare(engine: Engine, plan: Any, idle_s: float) -> None:
    """After a long idle, run the protocol's preparation again before going on."""
    policy = getattr(plan, "resume", None)
    limit = getattr(policy, "reprepare_after_idle_s", None)
    if limit is None or idle_s <= limit:
        return
    step = getattr(policy, "prepare", None)
    if step is None:
        raise RigError(f"{plan.path}: the resume policy asks for a new preparation after "
                       f"{limit:g} s idle but names no prepare step")
    from rig.protocol.model import Unit

    unit = Unit(id="reprepare", index=-1, label="preparation again after an idle rig",
                params={"idle_s": idle_s}, steps=(step,), estimated_s=step.duration_s)
    engine.prepend_reprepare(unit, idle_s)


def resume_plan_args(paths: RunPaths) -> dict[str, Any]:
    """What the journal says about the run: protocol path, seed, rig config, extras."""
    from rig.storage import Journal

    if not paths.journal.exists():
        raise ConfigError(f"{paths.journal}: no journal: is {paths.run_file} a run of "
                          "`rig run`?")
    records = Journal(paths.journal).records()
    first = next((r for r in records if r.get("event") == "run_started"), None)
    if first is None:
        raise ConfigError(f"{paths.journal}: the journal has no run_started record")
    ends = [r for r in records if r.get("event") == "run_end"]
    if ends and ends[-1].get("status") == "done":
        raise ConfigError(f"{paths.run_file}: the run is already complete; nothing to resume")
    return first
