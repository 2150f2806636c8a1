"""``rig run PROTOCOL [--sim] [--rig RIG.yaml] [--out DIR]`` and ``rig resume RUN``.

Exit codes: 0 done, 1 faulted, 2 invalid input, 130 interrupted (resumable with
``rig resume``). With ``--sim`` the simulated rig runs in this process on loopback and
the drivers reach it through the same wire protocols as the real instruments; its rig
config is ``protocols/rigs/sim.yaml``, or the simulated rig config ``--rig`` names
(``--rig protocols/rigs/sim-sdg.yaml``: the same rig with a Siglent SDG), whose
generator ``model:`` also picks the generator the simulated rig serves.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import select
import signal
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from rig.cli.helptext import verb
from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_FAULTED,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
    ConfigError,
    RigError,
)

log = logging.getLogger("rig")


def simulated_rig(*args: Any, **kw: Any) -> Any:
    """`rig.simulated.simulated_rig`, imported when a run needs it (not by `rig status`);
    a seam the fault matrix replaces."""
    from rig.simulated import simulated_rig as start

    return start(*args, **kw)


def _sim_rig_path() -> Path:
    from rig.protocol.rigload import SIM_RIG

    return SIM_RIG


def add_parsers(sub: Any) -> None:
    run = verb(sub, "run", "run a protocol on the rig; writes a run file and its journal",
               details="The run file (.h5), its journal (.journal.jsonl) and RUN.log (the\n"
                       "terminal's lines) go to --out, named after the protocol and the time.",
               examples=["rig run demo --sim                      # the library's demo, "
                         "simulated rig",
                         "rig run protocols/paper-wire.yaml --rig my-lab.yaml --out runs"],
               exits=(EXIT_OK, EXIT_FAULTED, EXIT_INVALID, EXIT_ENVIRONMENT,
                      EXIT_INTERRUPTED))
    run.add_argument("protocol", type=Path,
                     help="protocol YAML, or the name of one in the library (e.g. demo)")
    run.add_argument("--sim", action="store_true",
                     help="start the simulated rig on loopback and use its rig config")
    run.add_argument("--rig", type=Path, default=None,
                     help="the rig config to run on instead of the protocol's rig: (a file, "
                          "or a rig config of the library by name); with --sim a simulated "
                          "rig's config (default sim; sim-sdg: the generator a Siglent SDG)")
    run.add_argument("--out", type=Path, default=Path("runs"), help="run directory")
    run.add_argument("--seed", type=int, default=None,
                     help="order seed (default: the protocol's, else one drawn and recorded)")
    run.add_argument("--sim-seed", type=int, default=0, help="noise seed of the simulated rig")
    run.add_argument("--sim-config", type=Path, default=None,
                     help="simulated rig YAML (physics and sensors; see `rig sim serve`)")
    _notify_argument(run)
    res = verb(sub, "resume", "continue an interrupted run from its first unit not done",
               details="The run file is reopened and appended to; the rig is restored to the\n"
                       "state the run left it in. (The daemon's paused queue goes on with\n"
                       "'rig continue'.)",
               examples=["rig resume runs/paper-wire-20261213-153436.h5",
                         "rig resume RUN.h5 --recorded   # with the copies in the run file"],
               exits=(EXIT_OK, EXIT_FAULTED, EXIT_INVALID, EXIT_ENVIRONMENT,
                      EXIT_INTERRUPTED))
    res.add_argument("run", type=Path, nargs="?", default=None,
                     help="the run file (.h5) or its journal")
    res.add_argument("--recorded", action="store_true",
                     help="resume with the protocol and rig config recorded in the run "
                          "file, even where the originals exist")
    _notify_argument(res)


def _notify_argument(p: Any) -> None:
    p.add_argument("--notify", action="append", default=[], metavar="URL",
                   help="send a message there when the run faults, stays suspended, waits "
                        "for the operator, cannot confirm the safe state, or ends: an "
                        "Apprise URL (mailtos://, ntfy://, matrixs://, slack://, json:// ...), "
                        "env:NAME or file:PATH; repeatable, added to the rig config's "
                        "notify: section")


# ---- progress ------------------------------------------------------------------------
class ProgressLog:
    """Plain lines for what matters: unit starts and ends, faults, suspensions."""

    SHOWN = ("unit_start", "unit_end", "fault", "suspended", "recovered", "skip", "retry",
             "paused", "resumed", "reprepare", "operator")

    def __init__(self, stream: Any = None) -> None:
        self._stream = stream
        self.engine: Any = None

    @property
    def stream(self) -> Any:
        """The given stream, else the process's stdout at the time of writing (so the
        RUN.log tee sees the lines)."""
        return self._stream or sys.stdout

    def __call__(self, kind: str, message: str, data: dict[str, Any]) -> None:
        if kind not in self.SHOWN:
            return
        p = self.engine.progress if self.engine is not None else None
        head = f"[{p.units_done}/{p.units_total}]" if p else ""
        tail = ""
        if p is not None and kind == "unit_end":
            if p.last_force_n is not None:
                tail += f"  last mean force {p.last_force_n:.4g} N"
            if p.eta_wall_s is not None:
                tail += f"  ETA {_duration(p.eta_wall_s)}"
        print(f"{time.strftime('%H:%M:%S')} {head} {message}{tail}", file=self.stream,
              flush=True)


class ProgressDisplay(ProgressLog):
    """On a terminal: one live status line (unit, units done / total, ETA, last mean
    force, suspension) under the same event lines as `ProgressLog`."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.live import Live

        self.console = Console()
        super().__init__(self.console.file)
        self.live = Live(console=self.console, refresh_per_second=4, transient=True)
        self._last = 0.0

    def __enter__(self) -> ProgressDisplay:
        self.live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.live.stop()

    def __call__(self, kind: str, message: str, data: dict[str, Any]) -> None:
        if kind in self.SHOWN:
            self.console.print(f"{time.strftime('%H:%M:%S')} {message}", markup=False,
                               highlight=False)
        now = time.monotonic()
        if now - self._last > 0.25 or kind in ("unit_start", "unit_end"):
            self._last = now
            self.live.update(self._status())

    def _status(self) -> str:
        p = self.engine.progress if self.engine is not None else None
        if p is None:
            return "starting"
        parts = [f"[bold]{p.state}[/]", f"{p.units_done}/{p.units_total} units",
                 f"{p.unit_id or ''}"]
        if p.eta_wall_s is not None:
            parts.append(f"ETA {_duration(p.eta_wall_s)}")
        if p.last_force_n is not None:
            parts.append(f"last mean force {p.last_force_n:.4g} N")
        if p.suspended:
            parts.append(f"[red]suspended: {p.suspended}[/]")
        return "  ".join(parts)


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


@contextlib.contextmanager
def _signals(engine_box: list[Any]) -> Iterator[None]:
    """SIGINT/SIGTERM ask the engine to stop at the next block, in its safe state."""
    def handler(signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        if engine_box:
            engine_box[0].request_abort(f"{name} received")
        else:
            raise KeyboardInterrupt(name)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    # A file-size limit (ulimit -f) must be an error of the write (DiskFull: the rig made
    # safe, the run resumable), not the default SIGXFSZ that kills the process.
    old[signal.SIGXFSZ] = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ---- commands ------------------------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    from rig.protocol import load_protocol
    from rig.protocol.library import resolve

    args.protocol = resolve(args.protocol)
    rig_path = _library_rig(getattr(args, "rig", None))
    try:
        if args.sim:
            if rig_path is not None:
                from rig.simulated import check_simulated

                check_simulated(rig_path)
            rig = _sim_rig(rig_path)
        elif rig_path is not None:
            from rig.protocol.rigload import load_rig_for_validation

            rig = load_rig_for_validation(rig_path)[0]
        else:
            rig = None
        plan = load_protocol(args.protocol, seed=args.seed, rig=rig)
        if args.sim_config is not None:  # its problems before anything starts
            from rig.simulated import load_sim_config

            load_sim_config(args.sim_config)
    except RigError as exc:
        print(f"rig run: {exc}", file=sys.stderr)
        return EXIT_INVALID
    if not args.sim:
        _refuse_simulated_rig_without_sim(plan, rig_path)
    from rig.engine.session import new_run_paths

    paths = new_run_paths(args.out, plan.name)
    return _execute(plan, paths, sim=args.sim, sim_seed=args.sim_seed, resume=False,
                    sim_config=args.sim_config, rig_path=rig_path,
                    notify=getattr(args, "notify", None) or [])


def _library_rig(path: Path | None) -> Path | None:
    """``--rig``: a file, or the name of a rig config of the library (``sim-sdg``: the
    packaged protocols/rigs/sim-sdg.yaml, as a protocol is named by ``rig run demo``)."""
    if path is None or path.exists():
        return path
    rigs = _sim_rig_path().parent
    for candidate in (rigs / path.name, rigs / f"{path.name}.yaml"):
        if path.parent == Path(".") and candidate.is_file():
            return candidate
    return path


def _refuse_simulated_rig_without_sim(plan: Any, rig_path: Path | None = None) -> None:
    """`rig run` on a simulated rig's config (sim.yaml, sim-sdg.yaml ... of the library),
    with no simulated rig serving it."""
    rig = rig_path or plan.rig_path
    if rig is None:
        return
    rig = Path(rig).resolve()
    sim_rig = _sim_rig_path()
    if rig.parent != sim_rig.resolve().parent or not rig.name.startswith("sim"):
        return
    endpoints = sim_rig.parent / "sim-endpoints.json"
    if not endpoints.exists():
        raise ConfigError(f"{plan.path}: its rig config {rig_path or plan.rig_path} is a "
                          f"simulated rig's, and no simulated rig serves it "
                          f"({endpoints.name} is missing): add --sim (or start `rig sim "
                          f"serve --ports-file {endpoints}` first)")


def cmd_resume(args: argparse.Namespace) -> int:
    from rig.engine.resume import resume_sources
    from rig.engine.session import RunPaths

    paths = RunPaths.of(Path(args.run).expanduser().resolve())
    try:
        src = resume_sources(paths, recorded=bool(getattr(args, "recorded", False)))
        started = src.started
        sim = bool(started.get("sim"))
        rig_path = src.rig_path
        if sim:
            rig_path = _recorded_sim_rig(started, src.notes)
        rig = _sim_rig(rig_path) if sim else None
        if rig is None and src.rig_path is not None:
            from rig.protocol.rigload import load_rig_for_validation

            rig = load_rig_for_validation(src.rig_path)[0]
        plan = _resumed_plan(src, started, rig)
    except RigError as exc:
        print(f"rig resume: {exc}", file=sys.stderr)
        return EXIT_INVALID
    for note in src.notes:
        print(f"rig resume: {note}", flush=True)
    cfg = started.get("sim_config")
    return _execute(plan, paths, sim=sim, sim_seed=int(started.get("sim_seed", 0)),
                    resume=True, sim_config=Path(cfg) if cfg else None,
                    rig_path=rig_path, notify=getattr(args, "notify", None) or [])


def _resumed_plan(src: Any, started: dict[str, Any], rig: Any) -> Any:
    """The plan of the protocol a run started with. A run begun before units were
    required (its journal does not say ``units_required``) is read as the software then
    read it, bare numbers in SI (and the operator told), so the resumed units measure
    what the first ones did."""
    from rig.protocol import loads_protocol
    from rig.units import bare_numbers_in_si

    def load() -> Any:
        return loads_protocol(src.protocol_text, src.protocol_path,
                              seed=started.get("seed"), rig=rig)

    if started.get("units_required"):
        return load()
    with bare_numbers_in_si():
        plan = load()
    src.notes.append(f"{src.protocol_path}: this run started before units were required; "
                     "its protocol's bare numbers are read in SI, as they were then (a new "
                     "run of it needs units: `rig validate` names each line)")
    return plan


def _recorded_sim_rig(started: dict[str, Any], notes: list[str]) -> Path:
    """The simulated rig config a run on the simulated rig started with (the journal's
    ``rig``), sim.yaml when it is gone (said in ``notes``)."""
    recorded = started.get("rig")
    sim_rig = _sim_rig_path()
    if not recorded or Path(str(recorded)).resolve() == sim_rig.resolve():
        return sim_rig
    path = Path(str(recorded))
    if path.is_file():
        return path
    notes.append(f"the simulated rig's config {path} is gone: the run goes on with "
                 f"{sim_rig}")
    return sim_rig


def _sim_rig(path: Path | None = None) -> Any:
    """The simulated rig's config (sim.yaml, or the simulated rig config at ``path``),
    for validation before the simulator starts."""
    from rig.protocol.rigload import load_rig_for_validation, sim_rig_config

    if path is None or Path(path).resolve() == _sim_rig_path().resolve():
        return sim_rig_config()
    return load_rig_for_validation(Path(path))[0]


def _execute(plan: Any, paths: Any, *, sim: bool, sim_seed: int, resume: bool,
             sim_config: Path | None = None, rig_path: Path | None = None,
             notify: list[str] | None = None) -> int:
    """Run or resume on the rig, the terminal's lines kept in RUN.log beside the run
    file; errors not handled here reach `rig.cli`, which prints them as `rig <verb>: ...`
    with their exit code. ``notify``: the --notify URLs, added to the rig config's
    ``notify:`` section (`rig.notify`)."""
    with _log_beside(paths.run_file.with_suffix(".log"), resume=resume):
        return _run_logged(plan, paths, sim=sim, sim_seed=sim_seed, resume=resume,
                           sim_config=sim_config, rig_path=rig_path, notify=notify)


def _run_logged(plan: Any, paths: Any, *, sim: bool, sim_seed: int, resume: bool,
                sim_config: Path | None, rig_path: Path | None,
                notify: list[str] | None) -> int:
    from rig.config import load_rig_config
    from rig.engine.session import run_plan
    from rig.storage.schema import Entry  # /entry attributes (and the journal's keys)
    from simulators.simrig.config import SimConfigError

    progress: ProgressLog = (ProgressDisplay() if sys.stdout.isatty() else ProgressLog())
    box: list[Any] = []

    notifier: Any = None

    def hook(engine: Any) -> None:
        box.append(engine)
        progress.engine = engine
        if notifier is not None:
            notifier.attach(engine)

    def listener(kind: str, message: str, data: dict[str, Any]) -> None:
        progress(kind, message, data)
        if notifier is not None:
            notifier(kind, message, data)

    print(f"run file: {paths.run_file}", flush=True)
    try:
        display = (progress if isinstance(progress, ProgressDisplay)
                   else contextlib.nullcontext())
        simulated = (simulated_rig(sim_seed, sim_config,
                                   rig_config=rig_path or _sim_rig_path())
                     if sim else contextlib.nullcontext((None, None)))
        with _signals(box), display, simulated as (rig_sim, rig_cfg):
            if rig_sim is not None:
                from rig.simulated import SimHooks

                hooks = SimHooks(rig_sim)
            else:
                hooks = None
            if rig_cfg is None:
                rig_file = rig_path or plan.rig_path
                if rig_file is None:
                    raise ConfigError(f"{plan.path}: the protocol names no rig config "
                                      "('rig: rigs/lab.yaml'); use --sim for the simulated rig")
                rig_cfg = load_rig_config(rig_file)
            notifier = _notifier(rig_cfg, notify or [], plan, paths)
            try:
                outcome = run_plan(
                    plan, rig_cfg, paths, resume=resume,
                    operator=hooks.operator if hooks else _terminal_operator(plan, box),
                    mount=hooks.mount if hooks else None,
                    restore_world=hooks.restore_world if hooks else None,
                    listener=listener, engine_hook=hook,
                    extra={Entry.SIM: sim, Entry.SIM_SEED: sim_seed,
                           Entry.SIM_CONFIG: str(sim_config.resolve()) if sim_config else ""})
            except BaseException as exc:
                if notifier is not None:  # the run did not start (or stopped outside it)
                    interrupted = isinstance(exc, KeyboardInterrupt)
                    notifier.finish("interrupted" if interrupted else "faulted",
                                    f"the run did not start: {exc}" if not box else
                                    f"{type(exc).__name__}: {exc}")
                    notifier.close()
                raise
            if notifier is not None:
                notifier.finish(outcome.status, outcome.reason,
                                unsafe=[c.line() for c in outcome.unsafe],
                                safety=[c.line() for c in outcome.safety],
                                counts=outcome.counts)
                notifier.close()
    except KeyboardInterrupt:
        if box:
            raise  # the engine ran: its outcome is lost, the cli says so
        print("rig: interrupted before the run started; nothing moved", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SimConfigError as exc:
        raise ConfigError(f"the simulated rig's config: {exc}") from None
    counts = ", ".join(f"{k} {v}" for k, v in outcome.counts.items())
    print(f"{outcome.status}: {outcome.reason} ({counts})", flush=True)
    for check in outcome.unsafe:
        print(f"rig: WARNING: {check.line()}: check it before touching the cell",
              file=sys.stderr, flush=True)
    print(paths.run_file, flush=True)
    if outcome.status == "interrupted":
        print(f"resume with: rig resume {paths.run_file}", flush=True)
    return outcome.exit_code


def _notifier(rig_cfg: Any, urls: list[str], plan: Any, paths: Any) -> Any:
    """The run's `rig.notify.Notifier` (the rig config's ``notify:`` and ``--notify``),
    or None when no URL is given; its problems (an unset variable ...) are logged as
    warnings, never fatal."""
    from rig.notify import from_options

    notifier = from_options(getattr(rig_cfg, "notify", None), urls)
    if not notifier:
        return None
    print(f"notify: {', '.join(notifier.labels)}", flush=True)
    notifier.start_run(plan.name, paths.run_file)
    return notifier


class _Tee(io.TextIOBase):
    """A terminal stream that also writes its finished lines to a log file (a progress
    line redrawn with ``\r`` is logged as it last read). Once detached (the run is over)
    it only passes text on: a library that kept a reference to it during the run
    (colorama does, at import) must not write into a closed log."""

    def __init__(self, stream: TextIO, log_file: TextIO) -> None:
        self._stream, self._line = stream, ""
        self._log: TextIO | None = log_file

    def detach_log(self) -> None:
        self._log = None

    def write(self, text: str) -> int:
        self._stream.write(text)
        if self._log is not None:
            self._line += text
            *done, self._line = self._line.split("\n")
            for line in done:
                self._log.write(line.rsplit("\r", 1)[-1] + "\n")
        return len(text)

    def flush(self) -> None:
        self._stream.flush()
        if self._log is not None:
            self._log.flush()

    def isatty(self) -> bool:
        try:
            return self._stream.isatty()
        except ValueError:  # the stream under us was closed (at interpreter exit)
            return False

    @property
    def closed(self) -> bool:
        return bool(getattr(self._stream, "closed", False))


@contextlib.contextmanager
def _log_beside(path: Path, *, resume: bool) -> Iterator[None]:
    """RUN.log beside the run file: the lines the terminal shows, appended by a resume.
    A log that cannot be written is said once and the run goes on (the run file and
    journal are the record)."""
    try:
        log_file = path.open("a", encoding="utf-8")
    except OSError as exc:
        print(f"rig: no log beside the run file ({path}: {exc.strerror or exc})",
              file=sys.stderr)
        yield
        return
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    log_file.write(f"--- {'rig resume' if resume else 'rig run'} {stamp} ---\n")
    out, err = sys.stdout, sys.stderr
    tees = _Tee(out, log_file), _Tee(err, log_file)
    sys.stdout, sys.stderr = tees  # type: ignore[assignment]
    try:
        yield
    finally:
        for tee in tees:
            tee.flush()
            tee.detach_log()
        sys.stdout, sys.stderr = out, err
        with contextlib.suppress(OSError):
            log_file.close()


def _terminal_operator(plan: Any, box: list[Any]) -> Any:
    """The operator at this terminal: the question, what the rig confirmed (drive off,
    stage at rest), then Enter. A signal ends the wait (the engine is told first)."""
    if not getattr(plan, "attended", False) or not sys.stdin.isatty():
        return None

    def ask(message: str) -> None:
        from rig.engine.executor import Interrupted

        engine = box[0] if box else None
        safety = engine.progress.safety if engine is not None else None
        print(f"\nOPERATOR: {message}\n  {safety or ''}\npress Enter when done ", end="",
              flush=True)
        while True:
            ready, _, _ = select.select([sys.stdin], [], [], 0.2)
            if ready:
                sys.stdin.readline()
                return
            reason = engine.should_stop() if engine is not None else None
            if reason:
                raise Interrupted(reason)

    return ask
