"""The simulated rig's config (``rig run --sim --sim-config FILE``), read like a rig config.

``simulators.simrig`` validates the values (``SimRigConfig.from_dict``) but, standing
apart from rig, knows no lines; here the file goes through the hardened loader of
:mod:`rig.yamlsource` and each error is ``file:line key: message``, a ConfigError.
"""

from __future__ import annotations

import re
from pathlib import Path

from rig.errors import ConfigError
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
