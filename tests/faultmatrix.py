"""The fault matrix: every fault the simulated rig can inject, at every phase of a run.

One protocol (`PROTOCOL`) walks through every phase: a preparation, a tare, an operator
step, two pulls with their settle and return. A case injects one fault at the first
block of one phase (at the operator prompt for the operator phase) and checks, against
what the simulated instruments themselves report:

- the outcome and exit code its policy documents, and the fault kind recorded;
- the rig in its safe state at the end (`SimulatedRig.world()`: generator outputs off,
  stage at rest or braking, no DAQ task running);
- every force and lid sample the simulated DAQ delivered before the fault stored in
  the run file;
- the run file and the journal readable;
- the same units finished as an uninterrupted run (after `rig resume` where the run
  stopped).

In-process cases run on a rig config with short time-outs (`matrix_rig`), so a delayed
reply costs a fraction of a second; SIGTERM, kill -9 and a full disk run `rig run` in a
child process (`faultchild.py`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from enginekit import SIM_RIG

PHASES = ("prepare", "tare", "operator", "settle", "pull", "return")

PROTOCOL = """
protocol: matrix
rig: {rig}
attended: true
steps:
  - prepare: {{vibration: 100 %, duration: 3 min,
               record: {{force: raw, lid: raw, accel: 1 s every 1 min}}}}
  - tare: {{}}
  - operator: {{message: look at the cell}}
  - sweep:
      over: {{velocity: [2 mm/s]}}
      repeats: 2
      each:
        - pull: {{vibration: 100 %, distance: 4 mm, return: true, settle: 30 s,
                 record: {{force: raw, lid: raw, accel: 1 s every 10 s}}}}
on_fault: {{link_lost: suspend, overload: skip_unit, stage_fault: skip_unit,
           accel_out_of_band: suspend, lid_jump: skip_unit, default: retry, retries: 1}}
interlocks: {{accel_rms: {{min: 0.2 g}}, lid_jump: 0.5 mm, settle: 5 s}}
"""

#: Driver time-outs short enough that a delayed reply costs a fraction of a second.
TIMEOUTS = {"generator": "timeout: 0.3 s", "stage": "reply_timeout_s: 0.15"}


def matrix_rig(folder: Path) -> Path:
    """The simulated rig's config with short driver time-outs, written into ``folder``."""
    text = SIM_RIG.read_text(encoding="utf-8")
    text = text.replace("voltage_limit_high: 2.5 V}", f"voltage_limit_high: 2.5 V, "
                        f"{TIMEOUTS['generator']}}}")
    text = text.replace("microstep_m: 4.7625e-08}", f"microstep_m: 4.7625e-08, "
                        f"{TIMEOUTS['stage']}}}")
    text = text.replace("endpoints: sim-endpoints.json", "endpoints: none.json")
    assert TIMEOUTS["generator"] in text and TIMEOUTS["stage"] in text
    path = folder / "matrix-sim.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@dataclass(frozen=True)
class Fault:
    """One injectable fault: how to inject it, how the rig gets better, what it is."""

    name: str
    inject: Callable[[Any], None]  # (sim)
    kind: str | None  # the fault kind the engine must record (None: no fault)
    status: str = "done"  # the run's outcome under PROTOCOL's policies
    heal_on: str = "fault"  # the engine event at which the world is put right
    heal: Callable[[Any], None] = lambda sim: None
    phases: tuple[str, ...] = PHASES  # where its condition can happen
    why_not: str = ""  # why the other phases are left out
    later: bool = False  # seen at the next check, possibly in a later phase


def _sag(sim: Any) -> None:
    sim.sag_amplifier(0.3)


FAULTS: tuple[Fault, ...] = (
    Fault("generator link drop", lambda s: s.drop_generator_link(), "link_lost",
          heal_on="suspended", heal=lambda s: s.restore_generator_link()),
    Fault("stage link drop", lambda s: s.drop_stage_link(), "link_lost",
          heal_on="suspended", heal=lambda s: s.restore_stage_link()),
    Fault("DAQ link drop", lambda s: s.drop_daq_link(), "link_lost",
          heal_on="suspended", heal=lambda s: s.restore_daq_link()),
    Fault("generator garbled reply", lambda s: s.garble_generator_reply(), "instrument_fault"),
    Fault("stage garbled replies", lambda s: s.garble_stage_replies(2), "link_lost",
          heal_on="suspended"),
    Fault("generator reply delay", lambda s: s.delay_generator_replies(1.0), "link_lost",
          heal_on="suspended", heal=lambda s: s.delay_generator_replies(0.0)),
    Fault("stage reply delay", lambda s: s.delay_stage_replies(0.5), "link_lost",
          heal_on="suspended", heal=lambda s: s.delay_stage_replies(0.0)),
    Fault("DAQ read time-out", lambda s: s.daq_timeout_next_read(0), "daq_fault"),
    Fault("stage stall", lambda s: s.stall_stage(), "stage_fault", phases=("pull", "return"),
          why_not="a stall needs a moving stage"),
    Fault("stage limit", lambda s: s.hit_stage_limit(), "stage_fault",
          phases=("pull", "return"), why_not="a limit needs a moving stage"),
    Fault("stage driver disabled", lambda s: s.disable_stage_driver(), "stage_fault",
          heal=lambda s: s.enable_stage_driver()),
    Fault("force at the probe's range", lambda s: s.overload_force(20.0), "overload",
          heal=lambda s: s.clear_overload()),
    Fault("tension overload", lambda s: s.overload_force(3.5), "overload",
          heal=lambda s: s.clear_overload()),
    Fault("DAQ buffer overflow", lambda s: s.daq_overflow_next_read(), "daq_fault"),
    Fault("amplifier sag", _sag, "accel_out_of_band", heal_on="suspended",
          heal=lambda s: s.sag_amplifier(1.0), later=True),
    Fault("lid knock", lambda s: s.knock_lid(2e-3), "lid_jump",
          phases=("prepare", "tare", "settle", "pull", "return"),
          why_not="at the operator step the person may touch the cell: the lid "
                  "reference starts again after it"),
)

#: Faults of the process and the disk: injected in a child `rig run` (faultchild.py).
PROCESS_FAULTS = ("SIGTERM", "kill -9", "disk full")


def cases() -> list[tuple[str, str]]:
    """(fault, phase) for every fault at every phase where it can happen."""
    out = [(f.name, p) for f in FAULTS for p in f.phases]
    out += [(name, p) for name in PROCESS_FAULTS for p in PHASES]
    return out


def left_out() -> list[tuple[str, str, str]]:
    """(fault, phase, why) of the combinations that cannot happen."""
    return [(f.name, p, f.why_not) for f in FAULTS for p in PHASES if p not in f.phases]


def by_name(name: str) -> Fault:
    return next(f for f in FAULTS if f.name == name)


class Injector:
    """An engine hook that injects ``act(sim)`` at the first block of ``phase`` (or at
    the operator prompt), once; and puts the world right at ``heal_on``."""

    def __init__(self, phase: str, act: Callable[[Any], None],
                 heal_on: str | None = None, heal: Callable[[Any], None] | None = None,
                 on_fault: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.phase, self.act = phase, act
        self.heal_on, self.heal = heal_on, heal
        self.on_fault = on_fault
        self.done = False
        self.healed = False
        self._armed = False
        self.sim: Any = None
        self.t_injected: float | None = None

    def fire(self, sim: Any, t_s: float) -> None:
        if not self.done:
            self.done = True
            self.t_injected = t_s
            self.act(sim)

    def __call__(self, sim: Any, engine: Any, kind: str, message: str,
                 data: dict[str, Any]) -> None:
        self.sim = sim
        if engine is not None and not self._armed:
            self._armed = True

            def block(name: str, blk: Any) -> None:
                if name == self.phase:
                    self.fire(sim, engine.executor.t_s)

            engine.add_block_listener(block)
        if self.phase == "operator" and kind == "operator":
            self.fire(sim, data.get("t_s", math.nan))
        if kind == "fault" and self.on_fault is not None:
            self.on_fault(data)
        if self.done and not self.healed and kind == self.heal_on and self.heal:
            self.healed = True
            self.heal(sim)


def stored_before(path: Path, suffix: str, t_s: float) -> int:
    """Samples of the raw datasets ending in ``suffix`` that start before the run clock
    ``t_s`` (the phases that began before a fault; a retry starts at the fault's time,
    and a channel's t0 sits on its own sample grid, up to one sample early)."""
    import h5py

    from rig.storage import open_run
    from rig.storage.schema import Channel, Units

    total = 0
    with open_run(path) as f:  # in whatever state its writer left it
        for unit in f[Units.PATH].values():
            for attempt in unit.values():
                for name, ds in attempt.items():
                    if (name.endswith(suffix) and isinstance(ds, h5py.Dataset)
                            and float(ds.attrs.get(Channel.T0_S, math.inf))
                            < t_s - 1.5 / float(ds.attrs.get(Channel.RATE_HZ, 1e9))):
                        total += ds.shape[0]
    return total


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
