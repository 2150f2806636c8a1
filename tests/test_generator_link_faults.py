"""The faults both function generators' drivers meet the same way, each against its own
simulator speaking its own wire protocol (33522B SCPI over a socket, SDG over VXI-11):
slow replies are a lost link, a garbled reply is a typed error the next command recovers
from, and a safe state asked over a dead link reports instead of raising."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.sdg import SdgConfig, SiglentSdg
from rig.errors import GarbledReply, InstrumentError, LinkDown
from simulators.fgen33500 import Generator33500Server
from simulators.sdg import SdgServer

GENERATORS: dict[str, tuple[Callable[[], Any], Callable[[str], Any]]] = {
    "33522B": (Generator33500Server,
               lambda resource: Generator33500(GeneratorConfig(resource=resource,
                                                               timeout=0.3))),
    "SDG": (SdgServer, lambda resource: SiglentSdg(SdgConfig(resource=resource,
                                                             timeout=0.3))),
}


@pytest.fixture(params=list(GENERATORS))
def server_gen(request) -> Iterator[tuple[Any, Any]]:
    server_cls, make = GENERATORS[request.param]
    with server_cls() as server:
        gen = make(server.resource)
        yield server, gen
        gen.close()


def test_replies_too_slow_are_link_down(server_gen):
    server, gen = server_gen
    gen.configure()
    server.delay_replies(1.0)
    with pytest.raises(LinkDown, match="VI_ERROR_TMO"):
        gen.settings()
    server.delay_replies(0)
    assert gen.settings().frequency == 400.0


def test_a_garbled_reply_is_a_typed_error_then_recovers(server_gen):
    server, gen = server_gen
    gen.configure()
    server.garble_next_reply()
    with pytest.raises(GarbledReply) as info:
        gen.set_drive(2.0)
    assert isinstance(info.value, InstrumentError)
    assert gen.set_drive(2.0).amplitude_vpp == 2.0


def test_a_garbled_identity(server_gen):
    server, gen = server_gen
    server.garble_next_reply()
    with pytest.raises(GarbledReply):
        gen.identity()


def test_safe_state_on_a_dead_link_reports_without_raising(server_gen, caplog):
    server, gen = server_gen
    gen.configure()
    gen.output(True)
    server.drop_link()
    with caplog.at_level(logging.ERROR):
        report = gen.safe_state()
    assert report.confirmed is False and "not confirmed" in report.detail
    assert isinstance(gen.last_fault, LinkDown)
    assert "could not confirm" in caplog.text
