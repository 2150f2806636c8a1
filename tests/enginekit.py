"""Shared by the engine tests: run a protocol text on a fresh simulated rig."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.engine.session import RunPaths, new_run_paths, run_plan
from rig.protocol import load_protocol
from rig.protocol.rigload import sim_rig_config
from rig.simulated import SimHooks, simulated_rig

FAST = """
protocol: fast
rig: {rig}
seed: 7
steps:
  - prepare: {{vibration: 100 %, duration: 30 s, record: {{lid: {{stats: 1 s}}}}}}
  - tare: {{duration: 1 s}}
  - sweep:
      over: {{vibration: [0 %, 100 %], velocity: [1 mm/s, 3.3 mm/s]}}
      order: sequential
      each:
        - pull: {{intruder: wire, distance: 2 mm, return: true, record: {{force: auto}}}}
on_fault: {{{policy}}}
"""

SIM_RIG = Path(__file__).resolve().parent.parent / "protocols" / "rigs" / "sim.yaml"


def protocol(tmp_path: Path, text: str | None = None, *, policy: str = "default: abort",
             name: str = "p.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text if text is not None else FAST.format(rig=SIM_RIG, policy=policy),
                 encoding="utf-8")
    return p


@dataclass
class Result:
    outcome: Any
    paths: RunPaths
    events: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)
    engine: Any = None
    world: Any = None  # what the simulated instruments said right after the run


    def kinds(self) -> list[str]:
        return [k for k, _, _ in self.events]


def run(path: Path, *, on_event: Callable[..., None] | None = None, seed: int = 1,
        resume_paths: RunPaths | None = None, out: Path | None = None,
        wall_clock: Callable[[], float] | None = None, rig_config: Path = SIM_RIG,
        on_start: Callable[[Any], None] | None = None) -> Result:
    """Run (or resume) the protocol at ``path`` on a new simulated rig.

    ``on_event(sim, engine, kind, message, data)`` is called for every engine event: the
    test's hand on the simulated rig (fault injection) and on the engine (pause, abort).
    """
    plan = load_protocol(path, rig=sim_rig_config())
    paths = resume_paths or new_run_paths(out or path.parent / "runs", plan.name)
    events: list[tuple[str, str, dict[str, Any]]] = []
    box: dict[str, Any] = {}
    with simulated_rig(seed, rig_config=rig_config) as (sim, rig):
        hooks = SimHooks(sim)
        if on_start is not None:
            on_start(sim)

        def listener(kind: str, message: str, data: dict[str, Any]) -> None:
            events.append((kind, message, data))
            if on_event is not None:
                on_event(sim, box.get("engine"), kind, message, data)

        outcome = run_plan(plan, rig, paths, resume=resume_paths is not None,
                           operator=hooks.operator, mount=hooks.mount, listener=listener,
                           restore_world=hooks.restore_world,
                           engine_hook=lambda e: box.__setitem__("engine", e),
                           extra={"sim": True, "sim_seed": seed},
                           **({"wall_clock": wall_clock} if wall_clock else {}))
        world = sim.world() if hasattr(sim, "world") else None
    return Result(outcome, paths, events, box.get("engine"), world)


class Delivered:
    """Samples the simulated DAQ delivered, per sensor role, counted where the simulator
    hands them out (the world's count, not the engine's)."""

    def __init__(self, sim: Any) -> None:
        self.counts: dict[str, int] = {}
        physics = sim.physics
        roles = {v: k for k, v in physics.channels.items()}
        inner = physics.samples

        def samples(physical_channel: str, kind: str, first_index: int, count: int,
                    rate: float, start_s: float) -> Any:
            role = roles.get(physical_channel, physical_channel)
            self.counts[role] = self.counts.get(role, 0) + count
            return inner(physical_channel, kind, first_index, count, rate, start_s)

        physics.samples = samples  # the DAQ server calls it for every block it sends


def stored(path: Path, suffix: str) -> int:
    """Samples in every dataset of every attempt whose name ends with ``suffix``
    (e.g. "_force": pull_force, tare_force, return_force, pull_fault_force ...)."""
    import h5py

    from rig.storage.schema import Units

    total = 0
    with h5py.File(path, "r") as f:
        for unit in f[Units.PATH].values():
            for attempt in unit.values():
                for name, ds in attempt.items():
                    if name.endswith(suffix) and isinstance(ds, h5py.Dataset):
                        total += ds.shape[0]
    return total
