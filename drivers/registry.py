"""Which instrument models a rig config may name, and how each is built.

A rig config section names its instrument's model (``generator: {model: siglent-sdg,
...}``); without ``model:`` it is the model the rig has always had (`DEFAULTS`). Each
`Model` says which role it plays (`drivers.roles`), which class validates its section
(``from_dict(data, source, path)``, errors naming the key's own line) and which driver
class runs it (``driver(config)``). `open_driver` builds a driver and checks that it
fills its role, so a model that does not fit is refused when the rig is opened, naming
the rig file and the model.

Adding a model is its package (config + driver) and one `Model` line in `MODELS`; its
simulator, if it has one, is one line in ``simulators/simrig/models.py`` (the
simulators never import the drivers: the two meet at the wire and by the model's name).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.daq import DaqConfig, NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.roles import ROLES, missing
from drivers.sdg import SdgConfig, SiglentSdg
from drivers.zaber import StageConfig, ZaberStage
from rig.errors import ConfigError
from rig.yamlsource import KeyPath, Source

#: ``from_dict(data, source, path)`` of a model's config class.
ConfigReader = Callable[[Any, "str | Source", KeyPath], Any]


@dataclass(frozen=True)
class Model:
    """One instrument model a rig config can name."""

    name: str  # what the rig config's ``model:`` says
    role: str  # the rig config section: generator | stage | daq
    config: ConfigReader  # validates the section (without its ``model`` key)
    driver: Callable[[Any], Any]  # the driver, built from the validated config
    summary: str  # one line for docs and error messages
    #: A second instance's config, for a role the engine runs twice (the DAQ: a second
    #: acquisition for accelerometer snapshots), or None where there is none.
    companion: Callable[[Any], Any] | None = None


def _snapshot_daq(config: DaqConfig) -> DaqConfig | None:
    """The snapshot DAQ's config: the same sensors under task names of its own (DAQmx
    task names are unique, and the main acquisition may hold an accelerometer task of
    its own at the same time); None without an accelerometer."""
    if config.accel is None:
        return None
    return dataclasses.replace(config, task_prefix=f"{config.task_prefix}-snap")


MODELS: tuple[Model, ...] = (
    Model("keysight-33500b", "generator", GeneratorConfig.from_dict, Generator33500,
          "Keysight/Agilent 33500B series (33522B), raw SCPI over LAN"),
    Model("siglent-sdg", "generator", SdgConfig.from_dict, SiglentSdg,
          "Siglent SDG1000X / SDG2000X, raw SCPI over LAN"),
    Model("zaber-ascii", "stage", StageConfig.from_dict, ZaberStage,
          "Zaber stage, ASCII protocol over a serial port, pty or TCP"),
    Model("ni-daqmx", "daq", DaqConfig.from_dict, NiDaq,
          "NI DAQ through nidaqmx (local, or an NI gRPC device server)",
          companion=_snapshot_daq),
)

#: The model of a section that names none: the rig's instruments before models existed.
DEFAULTS: Mapping[str, str] = {"generator": "keysight-33500b", "stage": "zaber-ascii",
                               "daq": "ni-daqmx"}


def known(role: str) -> tuple[str, ...]:
    """The model names a ``role`` section may give, in `MODELS` order."""
    return tuple(m.name for m in MODELS if m.role == role)


def model(role: str, name: str) -> Model:
    """The `Model` ``name`` of ``role``; ConfigError naming the known ones."""
    for m in MODELS:
        if m.role == role and m.name == name:
            return m
    raise ConfigError(f"unknown {role} model {name!r}; known models: "
                      f"{', '.join(known(role))}")


def read_section(role: str, data: Any, source: str | Source = "<config>",
                 path: KeyPath = ()) -> tuple[str, Any]:
    """(model name, validated config) of a rig config section. The section's ``model``
    key picks the model (default `DEFAULTS`); the rest goes to its config class. An
    unknown model is a ConfigError naming the file, the line, the value and the models
    known for the role."""
    name = DEFAULTS[role]
    if isinstance(data, Mapping) and "model" in data:
        value = data["model"]
        if not isinstance(value, str) or value not in known(role):
            shown = value if isinstance(value, str | int | float | bool) or value is None \
                else type(value).__name__
            msg = (f"unknown {role} model {shown!r}; known models: "
                   f"{', '.join(known(role))}")
            if isinstance(source, Source):
                raise source.error((*path, "model"), msg)
            raise ConfigError(f"{source}: {msg}")
        name = value
        data = {k: v for k, v in data.items() if k != "model"}
    return name, model(role, name).config(data, source, path)


def open_driver(role: str, name: str, config: Any, *, rig: str | Path = "<rig>") -> Any:
    """The driver of model ``name`` for ``config``, checked against its role: a driver
    that lacks a member of the role is a ConfigError naming the rig file ``rig``, the
    model and what is missing. Nothing is contacted (drivers connect lazily)."""
    m = model(role, name)
    driver = m.driver(config)
    lacking = missing(driver, ROLES[role])
    if lacking:
        kind = type(driver)
        raise ConfigError(
            f"{rig}: the {role} model {name!r} ({kind.__module__}.{kind.__qualname__}) does "
            f"not fill the {ROLES[role].__name__} role: it has no {', '.join(lacking)}")
    return driver


def companion_config(role: str, name: str, config: Any) -> Any:
    """The config of the second instance the engine runs of ``role`` (see
    `Model.companion`), or None."""
    m = model(role, name)
    return m.companion(config) if m.companion is not None else None
