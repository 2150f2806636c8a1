"""The simulated rig, seen from rig: started with the rig config pointed at it
(`simulated_rig`), the stand-ins for the operator's hands (`SimHooks`), the check that a
``--sim`` rig config names only simulated addresses, and its own config
(``rig run --sim --sim-config FILE``), read like a rig config.

``simulators.simrig`` validates the values (``SimRigConfig.from_dict``) but, standing
apart from rig, knows no lines; here the file goes through the hardened loader of
:mod:`rig.yamlsource` and each error is ``file:line key: message``, a ConfigError.
"""

from __future__ import annotations

import contextlib
import json
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from rig.errors import ConfigError
from rig.protocol.rigload import SIM_RIG
from rig.yamlsource import Source, load
from simulators.simrig.config import SimConfigError, SimRigConfig


def load_sim_config(path: str | Path | None) -> SimRigConfig:
    """The simulated rig described by the YAML file at ``path`` (None: the built-in one).

    Raises ConfigError naming the file, the line and the key; nothing is started.
    """
    if path is None:
        return SimRigConfig()
    data, src = load(path)
    if data is None:  # an empty file: every section is optional
        return SimRigConfig()
    try:
        return SimRigConfig.from_dict(data, str(path))
    except SimConfigError as exc:
        raise _located(exc, src, str(path)) from None
    except (ValueError, TypeError, ArithmeticError) as exc:  # a value the model chokes on
        raise ConfigError(f"{src.location(())}: not a valid simulated rig config "
                          f"({type(exc).__name__}: {str(exc)[:200]})") from None


def _located(exc: SimConfigError, src: Source, name: str) -> ConfigError:
    message = str(exc).removeprefix(f"{name}: ").removeprefix("packing.params: ")
    if not exc.key:
        return ConfigError(f"{src.location(())}: {message}")
    path = tuple(exc.key.split("."))
    # "force.mode = 'x': must be ..." -> "file:7 force.mode: must be ... (got 'x')"
    m = re.match(rf"{re.escape(exc.key)} = (?P<value>.*?): (?P<why>.*)\Z", message, re.S)
    if m:
        message = f"{m['why']} (got {m['value']})"
    return src.error(path, message)


class SimHooks:
    """The simulated rig's stand-in for the operator's hands: intruders, confirmations."""

    def __init__(self, sim: Any) -> None:
        self.sim = sim

    def mount(self, intruder: Any) -> None:
        self.sim.mount_intruder(intruder.bead_diameter_m)

    def operator(self, message: str) -> None:
        print(f"operator (simulated, confirms at once): {message}", flush=True)

    def restore_world(self, state: Any) -> None:
        """A resumed run on a new simulated rig: the intruder the operator had mounted
        is still on the wire, as it would be on the real rig."""
        if state.intruder is not None:
            self.sim.mount_intruder(state.intruder.bead_diameter_m)


@contextlib.contextmanager
def simulated_rig(seed: int, config: Path | None = None, *,
                  rig_config: Path = SIM_RIG) -> Iterator[tuple[Any, Any]]:
    """A running `SimulatedRig` (built-in values, or the YAML ``config``) and the rig
    config ``rig_config`` (the simulated rig's own by default) pointed at it. The
    simulated rig serves the generator model ``rig_config`` names."""
    from rig.config import load_rig_config
    from rig.protocol.rigload import load_rig_for_validation
    from simulators.simrig import SimulatedRig
    from simulators.simrig.config import SimConfigError

    rig_config = Path(rig_config)
    check_simulated(rig_config)
    model = load_rig_for_validation(rig_config)[0].model("generator")
    sim_config = load_sim_config(config)
    try:
        sim = SimulatedRig(sim_config, seed=seed, generator=model)
    except SimConfigError as exc:
        raise ConfigError(f"{rig_config}: {exc}") from None
    with sim, tempfile.TemporaryDirectory() as tmp:
        ports = Path(tmp) / "endpoints.json"
        ports.write_text(json.dumps(sim.endpoints()), encoding="utf-8")
        yield sim, load_rig_config(rig_config, endpoints=ports)


#: The addresses a simulated rig's config takes from the simulated rig's endpoints
#: (``${stage`` is ``${stage}`` or ``${stage_pty}``).
SIM_ADDRESSES = ("${fgen}", "${stage", "${daq}")


def check_simulated(path: Path) -> None:
    """A rig config given with --sim must point the drivers at the simulated rig (its
    addresses the endpoints' ``${fgen}``, ``${stage}``, ``${daq}``), never at hardware."""
    data, _ = load(path)
    found: list[str] = []
    stack = [data]
    while stack:  # every text value of the document: where a ${...} can be
        value = stack.pop()
        if isinstance(value, dict):
            stack.extend(value.values())
        elif isinstance(value, list):
            stack.extend(value)
        elif isinstance(value, str):
            found.append(value)
    texts = " ".join(found)
    if not all(a in texts for a in SIM_ADDRESSES):
        raise ConfigError(f"{path}: not a simulated rig's config: with --sim the rig's "
                          "addresses must be the simulated rig's (${fgen}, ${stage}, ${daq}, "
                          "as in protocols/rigs/sim.yaml); without --sim it runs on the "
                          "instruments it names")
