"""Zaber's own client library (zaber-motion) drives the simulated stage unmodified.

Only generic commands are used: the library's ``identify`` fetches a device database
from the internet, which tests never reach.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from simulators.clock import VirtualClock
from simulators.zaber import SPEED_FACTOR, AxisParams, ZaberAxisSim, ZaberPtyServer, ZaberTcpServer

zaber_motion = pytest.importorskip(
    "zaber_motion", reason="zaber-motion is not installed (pip install zaber-motion)"
)
zm = pytest.importorskip("zaber_motion.ascii")


@pytest.fixture(params=["tcp", "pty"])
def vendor(request: pytest.FixtureRequest) -> Iterator[tuple[VirtualClock, ZaberAxisSim, object]]:
    clock = VirtualClock()
    axis = ZaberAxisSim(clock, AxisParams(start_position=100_000))
    if request.param == "tcp":
        server: ZaberTcpServer | ZaberPtyServer = ZaberTcpServer(axis)
        server.start()
        conn = zm.Connection.open_tcp("127.0.0.1", server.port)
    else:
        server = ZaberPtyServer(axis)
        server.start()
        conn = zm.Connection.open_serial_port(server.device_path)
    try:
        yield clock, axis, conn
    finally:
        conn.close()
        server.stop()


def test_vendor_client_moves_the_simulated_stage(vendor: tuple) -> None:
    clock, axis, conn = vendor
    reply = conn.generic_command("get pos", device=1, axis=1)
    assert (reply.device_address, reply.axis_number, reply.reply_flag, reply.status,
            reply.warning_flag, reply.data) == (1, 1, "OK", "IDLE", "WR", "100000")
    reply = conn.generic_command("move vel 344", device=1, axis=1)
    assert reply.status == "BUSY"
    clock.advance(10)
    pos = int(conn.generic_command("get pos", device=1, axis=1).data)
    assert pos == round(axis.position_at())
    assert axis.velocity_at() == pytest.approx(344 / SPEED_FACTOR)
    conn.generic_command("stop", device=1, axis=1)
    clock.advance(1)
    reply = conn.generic_command("warnings clear", device=1, axis=1)
    assert reply.data.split() == ["02", "WR", "NI"]
    with pytest.raises(zaber_motion.CommandFailedException, match="BADDATA"):
        conn.generic_command("move abs 99999999", device=1, axis=1)
    devices = conn.detect_devices(identify_devices=False)
    assert [d.device_address for d in devices] == [1]
