"""The generator models the simulated rig can serve, by the name a rig config gives them.

A rig config's ``generator: {model: siglent-sdg, ...}`` picks the driver (the drivers'
registry, `drivers.registry`); the simulated rig serving that config picks the
simulator of the same name here. The two registries meet only by the model's name (the
simulators never import the drivers); a test checks that every simulated model is one
the drivers know.

Adding a simulated generator model is its simulator package and one `SimGenerator`
line in `GENERATORS`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from simulators.fgen33500 import Generator33500Server
from simulators.sdg import SdgServer
from simulators.simrig.config import SimConfigError


class ChannelOutput(Protocol):
    """One generator output as the rig's physics and `SimulatedRig.world` read it."""

    @property
    def output_on(self) -> bool: ...
    @property
    def function(self) -> str: ...
    @property
    def frequency(self) -> float: ...  # Hz
    @property
    def amplitude_vpp(self) -> float: ...  # V peak-to-peak at the configured load


class GeneratorServer(Protocol):
    """What the simulated rig asks of a simulated generator (a `simulators.scpi`
    server): its life cycle, where it is, its outputs, and the faults tests inject."""

    host: str
    port: int
    instrument: Any  # its model: ``execute(message)`` runs one message, as if sent

    def start(self) -> Any: ...
    def stop(self) -> None: ...
    @property
    def resource(self) -> str: ...
    @property
    def link_up(self) -> bool: ...
    def channel_state(self, n: int) -> ChannelOutput: ...
    def snapshot(self) -> Any: ...  # .channels: both outputs
    def drop_link(self) -> None: ...
    def restore_link(self) -> None: ...
    def delay_replies(self, seconds: float) -> None: ...
    def garble_next_reply(self) -> None: ...
    def traffic(self) -> list[tuple[str, bytes]]: ...
    def clear_traffic(self) -> None: ...


def _keysight_section(resource: str, max_vpp: float) -> dict[str, Any]:
    # A zero-offset square wave of max_vpp stays inside the 33522B's VOLT:LIM. The
    # limits are written as a rig config has them, with their unit.
    return {"resource": resource, "max_drive_vpp": max_vpp,
            "voltage_limit_low": f"{-max_vpp / 2!r} V", "voltage_limit_high": f"{max_vpp / 2!r} V"}


def _sdg_section(resource: str, max_vpp: float) -> dict[str, Any]:
    return {"resource": resource, "max_drive_vpp": max_vpp}


@dataclass(frozen=True)
class SimGenerator:
    """One simulated generator model."""

    name: str  # the rig config's ``model:``
    server: Callable[[], GeneratorServer]  # a new, not yet started, server
    #: The rig config's generator section (without ``model``) that points the model's
    #: driver at a server at VISA ``resource`` with a drive ceiling of ``max_vpp``.
    section: Callable[[str, float], dict[str, Any]]


GENERATORS: Sequence[SimGenerator] = (
    SimGenerator("keysight-33500b", Generator33500Server, _keysight_section),
    SimGenerator("siglent-sdg", SdgServer, _sdg_section),
)
DEFAULT_GENERATOR = "keysight-33500b"


def simulated_generators() -> tuple[str, ...]:
    return tuple(g.name for g in GENERATORS)


def generator(name: str) -> SimGenerator:
    """The simulated generator model ``name``; SimConfigError naming the known ones."""
    for g in GENERATORS:
        if g.name == name:
            return g
    raise SimConfigError(f"generator model {name!r} has no simulator; simulated models: "
                         f"{', '.join(simulated_generators())}", "generator.model")
