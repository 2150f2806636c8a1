"""The instruments the daemon owns for its whole life: the simulated rig (started once,
kept running between jobs) or the rig config of the real rig."""

from __future__ import annotations

import contextlib
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger("rig.daemon")


class RigHandle:
    """``config`` (what `run_plan` connects to), ``validation`` (what submit checks
    protocols against), ``mount`` (the simulated hands, or None on the real rig)."""

    def __init__(self, *, sim: bool, rig_path: Path | None = None, sim_seed: int = 0) -> None:
        self.sim_flag = sim
        self.rig_path = rig_path
        self.sim_seed = sim_seed
        self.sim: Any = None
        self.config: Any = None
        self.validation: Any = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> RigHandle:
        if self.sim_flag:
            from rig.protocol.rigload import sim_rig_config
            from rig.simulated import SimHooks, simulated_rig

            self.sim, self.config = self._stack.enter_context(simulated_rig(self.sim_seed))
            self.validation = sim_rig_config()
            self._hooks = SimHooks(self.sim)
        else:
            from rig.config import load_rig_config
            from rig.protocol.rigload import load_rig_for_validation

            assert self.rig_path is not None
            self.config = load_rig_config(self.rig_path)
            self.validation = load_rig_for_validation(self.rig_path)[0]
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stack.close()

    @property
    def mount(self) -> Any:
        return self._hooks.mount if self.sim_flag else None

    @property
    def restore_world(self) -> Any:
        """On a resume, the simulated rig is told what the interrupted run had set up
        (the real instruments keep their own state)."""
        return self._hooks.restore_world if self.sim_flag else None

    @property
    def description(self) -> str:
        if self.sim_flag:
            return f"simulated rig (seed {self.sim_seed})"
        return f"rig config {self.rig_path}"

    def safe_state(self) -> str:
        """Connect to every instrument and leave it safe (outputs off, stage stopped);
        what each one confirmed, in words. Never raises."""
        from rig.engine.safety import safe_state
        from rig.engine.session import open_instruments

        try:
            with open_instruments(self.config) as inst:
                checks = safe_state(inst.named())
        except Exception as exc:
            log.error("safe state at start not confirmed: %s", exc)
            return f"safe state NOT confirmed: the instruments cannot be reached: {exc}"
        lines = "; ".join(c.line() for c in checks)
        if any(not c.confirmed for c in checks):
            log.error("safe state at start not confirmed: %s", lines)
            return f"safe state NOT confirmed: {lines}"
        return lines
