"""``rig run PROTOCOL [--sim] [--out DIR]`` and ``rig resume RUN``.

Exit codes: 0 done, 1 faulted, 2 invalid input, 130 interrupted (resumable with
``rig resume``). With ``--sim`` the simulated rig runs in this process on loopback and
the drivers reach it through the same wire protocols as the real instruments.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rig.errors import ConfigError, RigError

log = logging.getLogger("rig")

EXIT_INVALID = 2
SIM_RIG = Path(__file__).resolve().parent.parent / "protocols" / "rigs" / "sim.yaml"


def add_parsers(sub: Any) -> None:
    run = sub.add_parser("run", help="run a protocol; writes a run file and its journal")
    run.add_argument("protocol", type=Path, help="protocol YAML")
    run.add_argument("--sim", action="store_true",
                     help="start the simulated rig on loopback and use its rig config")
    run.add_argument("--out", type=Path, default=Path("runs"), help="run directory")
    run.add_argument("--seed", type=int, default=None,
                     help="order seed (default: the protocol's, else one drawn and recorded)")
    run.add_argument("--sim-seed", type=int, default=0, help="noise seed of the simulated rig")
    run.add_argument("--sim-config", type=Path, default=None,
                     help="simulated rig YAML (physics and sensors; see `rig sim serve`)")
    res = sub.add_parser("resume", help="continue an interrupted run with its first unit "
                                        "not done (or, with no run, the daemon's queue)")
    res.add_argument("run", type=Path, nargs="?", default=None,
                     help="the run file (.h5) or its journal; without it, resume the "
                          "daemon's paused queue")
    res.add_argument("--state-dir", type=Path, default=None,
                     help="the daemon's state dir (for a bare `rig resume`)")


# ---- the simulated rig ---------------------------------------------------------------
class SimHooks:
    """The simulated rig's stand-in for the operator's hands: intruders, confirmations."""

    def __init__(self, sim: Any) -> None:
        self.sim = sim

    def mount(self, intruder: Any) -> None:
        self.sim.mount_intruder(intruder.bead_diameter_m)

    def operator(self, message: str) -> None:
        print(f"operator (simulated, confirms at once): {message}", flush=True)


@contextlib.contextmanager
def simulated_rig(seed: int, config: Path | None = None) -> Iterator[tuple[Any, Any]]:
    """A running `SimulatedRig` (built-in values, or the YAML ``config``) and the sim rig
    config pointed at it."""
    from rig.config import load_rig_config
    from simulators.simrig import SimulatedRig
    from simulators.simrig.serve import load_config

    sim_config = load_config(str(config) if config is not None else None)
    with SimulatedRig(sim_config, seed=seed) as sim, tempfile.TemporaryDirectory() as tmp:
        ports = Path(tmp) / "endpoints.json"
        ports.write_text(json.dumps(sim.endpoints()), encoding="utf-8")
        yield sim, load_rig_config(SIM_RIG, endpoints=ports)


# ---- progress ------------------------------------------------------------------------
class ProgressLog:
    """Plain lines for what matters: unit starts and ends, faults, suspensions."""

    SHOWN = ("unit_start", "unit_end", "fault", "suspended", "recovered", "skip", "retry",
             "paused", "resumed", "reprepare", "operator")

    def __init__(self, stream: Any = None) -> None:
        self.stream = stream or sys.stdout
        self.engine: Any = None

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
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ---- commands ------------------------------------------------------------------------
def cmd_run(args: argparse.Namespace) -> int:
    from rig.protocol import load_protocol

    try:
        plan = load_protocol(args.protocol, seed=args.seed, rig=_sim_rig() if args.sim else None)
    except RigError as exc:
        print(f"rig run: {exc}", file=sys.stderr)
        return EXIT_INVALID
    from rig.engine.session import new_run_paths

    paths = new_run_paths(args.out, plan.name)
    return _execute(plan, paths, sim=args.sim, sim_seed=args.sim_seed, resume=False,
                    sim_config=args.sim_config)


def cmd_resume(args: argparse.Namespace) -> int:
    from rig.engine.session import RunPaths, resume_plan_args
    from rig.protocol import load_protocol

    paths = RunPaths.of(args.run)
    try:
        started = resume_plan_args(paths)
        sim = bool(started.get("sim"))
        plan = load_protocol(Path(started["protocol"]), seed=started.get("seed"),
                             rig=_sim_rig() if sim else None)
        if plan.sha256 != started.get("sha256"):
            raise ConfigError(f"{plan.path} changed since the run started (sha256 "
                              f"{started.get('sha256', '?')[:12]} then, {plan.sha256[:12]} "
                              "now): resume needs the protocol the run was started with")
    except RigError as exc:
        print(f"rig resume: {exc}", file=sys.stderr)
        return EXIT_INVALID
    cfg = started.get("sim_config")
    return _execute(plan, paths, sim=sim, sim_seed=int(started.get("sim_seed", 0)),
                    resume=True, sim_config=Path(cfg) if cfg else None)


def _sim_rig() -> Any:
    """The simulated rig's config, for validation before the simulator starts."""
    from rig.protocol.rigload import load_rig_for_validation

    return load_rig_for_validation(SIM_RIG)[0]


def _execute(plan: Any, paths: Any, *, sim: bool, sim_seed: int, resume: bool,
             sim_config: Path | None = None) -> int:
    from rig.config import load_rig_config
    from rig.engine.session import run_plan

    progress: ProgressLog = (ProgressDisplay() if sys.stdout.isatty() else ProgressLog())
    box: list[Any] = []

    def hook(engine: Any) -> None:
        box.append(engine)
        progress.engine = engine

    print(f"run file: {paths.run_file}", flush=True)
    try:
        display = (progress if isinstance(progress, ProgressDisplay)
                   else contextlib.nullcontext())
        with _signals(box), display, (simulated_rig(sim_seed, sim_config) if sim
                             else contextlib.nullcontext((None, None))) as (rig_sim, rig_cfg):
            hooks = SimHooks(rig_sim) if rig_sim is not None else None
            if rig_cfg is None:
                if plan.rig_path is None:
                    raise ConfigError(f"{plan.path}: the protocol names no rig config "
                                      "('rig: rigs/lab.yaml'); use --sim for the simulated rig")
                rig_cfg = load_rig_config(plan.rig_path)
            outcome = run_plan(plan, rig_cfg, paths, resume=resume,
                               operator=hooks.operator if hooks else _terminal_operator(plan),
                               mount=hooks.mount if hooks else None,
                               listener=progress, engine_hook=hook,
                               extra={"sim": sim, "sim_seed": sim_seed,
                                      "sim_config": str(sim_config.resolve())
                                      if sim_config else ""})
    except KeyboardInterrupt:
        print("rig: interrupted before the run started; nothing moved", file=sys.stderr)
        return 130
    except ConfigError as exc:
        print(f"rig: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except Exception as exc:
        from simulators.simrig.config import SimConfigError

        if not isinstance(exc, SimConfigError):
            raise
        print(f"rig: the simulated rig's config: {exc}", file=sys.stderr)
        return EXIT_INVALID
    except RigError as exc:
        print(f"rig: {exc}", file=sys.stderr)
        return 1
    counts = ", ".join(f"{k} {v}" for k, v in outcome.counts.items())
    print(f"{outcome.status}: {outcome.reason} ({counts})", flush=True)
    print(paths.run_file, flush=True)
    if outcome.status == "interrupted":
        print(f"resume with: rig resume {paths.run_file}", flush=True)
    return outcome.exit_code


def _terminal_operator(plan: Any) -> Any:
    if not getattr(plan, "attended", False) or not sys.stdin.isatty():
        return None

    def ask(message: str) -> None:
        input(f"\nOPERATOR: {message}\npress Enter when done ")

    return ask
