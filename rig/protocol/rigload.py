"""The rig config a protocol names, readable even when its simulator is not running.

The simulated rig's config takes its addresses from an endpoints file that only
``rig sim serve`` writes. Validation needs the limits and rates, never the addresses:
when the endpoints file is missing, every ``${...}`` placeholder is filled with a
dummy address of the right shape, for validation only, and a warning says so.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rig.config import RigConfig, load_rig_config, rig_config_from
from rig.yamlsource import load

_PLACEHOLDER = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_.]*)\}")
_DUMMY = {"fgen": "TCPIP::127.0.0.1::5025::SOCKET", "stage": "socket://127.0.0.1:1",
          "daq": "127.0.0.1:1"}


def dummy_endpoints(text: str) -> dict[str, Any]:
    """An endpoints mapping giving every placeholder of ``text`` a well-formed value."""
    out: dict[str, Any] = {}
    channel = 0
    for name in dict.fromkeys(_PLACEHOLDER.findall(text)):
        *parents, leaf = name.split(".")
        node = out
        for part in parents:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):  # both ${a} and ${a.b}: the config is wrong
                break
            node = child
        else:
            if name in _DUMMY:
                node[leaf] = _DUMMY[name]
            elif "channel" in name:
                channel += 1  # distinct, since the DAQ config refuses a shared channel
                node[leaf] = f"cDAQ1Mod{channel}/ai0"
            else:
                node.setdefault(leaf, "placeholder")
    return out


def load_rig_for_validation(path: Path) -> tuple[RigConfig, list[str]]:
    """The rig config at ``path`` and warnings; raises ConfigError when it is invalid."""
    data, src = load(path)
    endpoints = data.get("endpoints") if isinstance(data, Mapping) else None
    if isinstance(endpoints, str):
        file = Path(endpoints) if Path(endpoints).is_absolute() else path.parent / endpoints
        if not file.exists():
            ports = dummy_endpoints("\n".join(_strings(data)))
            rig = rig_config_from(data, src, path, ports)
            return rig, [f"{path}: the endpoints file {file} does not exist (no simulator "
                         "running): addresses were not checked, limits and rates were"]
    return load_rig_config(path), []


def _strings(value: Any) -> list[str]:
    """Every text value of a parsed document (the places a ``${...}`` can be)."""
    out: list[str] = []
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, Mapping):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, str):
            out.append(v)
    return out


#: The protocol library and rig configs shipped with the package: ``protocols/`` in
#: the source tree (``rig/library`` links to it), ``rig/library`` in an installed wheel.
LIBRARY = Path(__file__).resolve().parent.parent / "library"
#: The simulated rig's own config (``--sim``).
SIM_RIG = LIBRARY / "rigs" / "sim.yaml"


def sim_rig_config() -> RigConfig:
    """The simulated rig's config, for validation before the simulator starts (as
    ``rig run --sim`` and ``rig validate --sim`` check a protocol)."""
    return load_rig_for_validation(SIM_RIG)[0]
