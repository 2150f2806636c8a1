"""The simulated Zaber device through raw pyserial, on TCP and on a pty."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from simulators.clock import VirtualClock
from simulators.zaber import (
    ACCEL_FACTOR,
    SPEED_FACTOR,
    AxisParams,
    ZaberAxisSim,
    ZaberPtyServer,
    ZaberTcpServer,
    lrc,
    motion,
)

A = 205 * ACCEL_FACTOR  # default acceleration [ustep/s^2]


class Rig:
    def __init__(self, clock: VirtualClock, axis: ZaberAxisSim, port: serial.Serial,
                 server: ZaberTcpServer | ZaberPtyServer) -> None:
        self.clock, self.axis, self.port, self.server = clock, axis, port, server

    def ask(self, line: str, end: str = "\n") -> str:
        self.port.write((line + end).encode())
        return self.port.readline().decode()

    def silent(self, line: str) -> bool:
        """True if the device sends nothing back to ``line``."""
        self.port.write((line + "\n").encode())
        return self.port.readline() == b""


def _open(kind: str, axis: ZaberAxisSim) -> tuple[ZaberTcpServer | ZaberPtyServer, serial.Serial]:
    if kind == "tcp":
        server: ZaberTcpServer | ZaberPtyServer = ZaberTcpServer(axis)
        server.start()
        return server, serial.serial_for_url(f"socket://127.0.0.1:{server.port}", timeout=0.2)
    server = ZaberPtyServer(axis)
    server.start()
    return server, serial.Serial(server.device_path, 115200, timeout=0.2)


@pytest.fixture(scope="module", params=["tcp", "pty"])
def link(request: pytest.FixtureRequest) -> Iterator[tuple[str, object, serial.Serial]]:
    # one server and port per transport for the module: pyserial's socket close waits 0.3 s
    server, port = _open(request.param, ZaberAxisSim(VirtualClock()))
    yield request.param, server, port
    port.close()
    server.stop()


@pytest.fixture
def rig(link: tuple[str, ZaberTcpServer | ZaberPtyServer, serial.Serial]) -> Rig:
    _, server, port = link
    clock = VirtualClock()
    axis = ZaberAxisSim(clock, AxisParams(start_position=100_000))
    server.axis = axis  # a fresh device behind the same wire
    server.delay_replies(0)
    port.reset_input_buffer()
    return Rig(clock, axis, port, server)


def test_message_id_echoed_and_checksum_appended(rig: Rig) -> None:
    assert rig.ask("/1 1 42 get pos") == "@01 1 42 OK IDLE WR 100000\r\n"
    body = "1 1 07 get pos"
    reply = rig.ask(f"/{body}:{lrc(body)}")
    text, cs = reply[1:].rstrip("\r\n").rsplit(":", 1)
    assert text == "01 1 07 OK IDLE WR 100000" and cs == lrc(text)
    assert rig.ask("/1 get deviceid") == "@01 0 OK IDLE WR 50081\r\n"


def test_bad_checksum_and_foreign_address_are_ignored(rig: Rig) -> None:
    assert rig.silent("/1 1 07 get pos:00")
    assert rig.silent("/2 1 get pos")
    assert rig.ask("/0 1 get pos").startswith("@01 1 OK")  # device 0 is everyone


@pytest.mark.parametrize("end", ["\r", "\n", "\r\n"])
def test_any_line_end(rig: Rig, end: str) -> None:
    assert rig.ask("/1 1 get resolution", end) == "@01 1 OK IDLE WR 64\r\n"


def test_rejections(rig: Rig) -> None:
    def reason(line: str) -> str:
        reply = rig.ask(line).split()
        assert reply[2] == "RJ", reply
        return reply[-1]

    assert reason("/1 1 fly away") == "BADCOMMAND"
    assert reason("/1 1 get nothing") == "BADCOMMAND"
    assert reason("/1 1 move abs 99999999") == "BADDATA"
    assert reason("/1 1 move abs -1") == "BADDATA"
    assert reason("/1 1 move rel 12.5") == "BADDATA"
    assert reason("/1 1 move vel 99999999") == "BADDATA"
    assert reason("/1 1 set maxspeed lots") == "BADDATA"
    assert reason("/1 2 get pos") == "BADAXIS"
    assert rig.ask("/1 1 123 get pos").startswith("@01 1 RJ IDLE WR BADMESSAGEID")
    assert reason("/1 1 get system.serial") == "DEVICEONLY"
    rig.ask("/1 1 move rel 1000")
    assert reason("/1 1 set pos 0") == "STATUSBUSY"
    rig.axis.reject_next("AGAIN")
    assert reason("/1 1 get pos") == "AGAIN"
    rig.axis.disable_driver()
    assert reason("/1 1 move rel 10") == "DRIVERDISABLED"


def test_identity_settings(rig: Rig) -> None:
    assert rig.ask("/1 0 get system.serial").split()[-1] == "12345"
    assert rig.ask("/1 0 get version").split()[-1] == "7.38"
    assert rig.ask("/1 0 get system.axiscount").split()[-1] == "1"
    assert rig.ask("/1 1 get limit.min").split()[-1] == "0"
    assert rig.ask("/1 1 get limit.max").split()[-1] == "2099738"


def test_busy_while_the_virtual_clock_runs(rig: Rig) -> None:
    assert rig.ask("/1 1 01 move rel 10000") == "@01 1 01 OK BUSY WR 0\r\n"
    assert rig.ask("/1 1 02").split()[4] == "BUSY"  # status poll
    rig.clock.advance(0.05)
    assert rig.ask("/1 1 03").split()[4] == "BUSY"
    rig.clock.advance(10)
    assert rig.ask("/1 1 04") == "@01 1 04 OK IDLE WR 0\r\n"
    assert rig.ask("/1 1 get pos").split()[-1] == "110000"


def test_trapezoidal_profile_in_closed_form(rig: Rig) -> None:
    data = 100_000
    v = data / SPEED_FACTOR
    rig.ask(f"/1 1 move vel {data}")
    t_ramp = v / A
    for t in (0.3 * t_ramp, 0.9 * t_ramp):
        assert rig.axis.position_at(t) == pytest.approx(100_000 + 0.5 * A * t * t, abs=1e-6)
        assert rig.axis.velocity_at(t) == pytest.approx(A * t)
    rig.clock.advance(2.0)
    expected = 100_000 + v * (2.0 - t_ramp / 2)
    assert int(rig.ask("/1 1 get pos").split()[-1]) == round(expected)
    assert rig.axis.velocity_m() == pytest.approx(v * 0.047625e-6)
    # the plan ends by braking to rest at the limit
    assert rig.axis.segments[-2][3] == pytest.approx(-A)
    assert rig.axis.segments[-1][1:4] == (2_099_738, 0.0, 0.0)
    ramp = next(seg for seg in rig.axis.segments if seg[3] != 0)
    assert ramp[3] == pytest.approx(A) and ramp[4] - ramp[0] == pytest.approx(t_ramp)


def test_move_vel_stops_at_the_software_limit(rig: Rig) -> None:
    rig.ask("/1 1 move vel -200000")
    rig.clock.advance(60)
    assert rig.ask("/1 1 get pos").split()[-1] == "0"
    assert rig.ask("/1 1").split()[3] == "IDLE"
    rig.ask("/1 1 set maxspeed 12000000")
    rig.ask("/1 1 move vel 12000000")
    rig.clock.advance(60)
    assert rig.ask("/1 1 get pos").split()[-1] == "2099738"


def test_stop_decelerates_and_flags_the_interrupted_move(rig: Rig) -> None:
    data = 50_000
    v = data / SPEED_FACTOR
    rig.ask(f"/1 1 move vel {data}")
    rig.clock.advance(1.0)
    x_stop = rig.axis.position_at()
    assert rig.ask("/1 1 stop").split()[3] == "BUSY"
    assert "NI" in rig.ask("/1 1 warnings").split()[5:]
    rig.clock.advance(v / A / 2)
    assert rig.ask("/1 1").split()[3] == "BUSY"
    rig.clock.advance(v / A)
    assert rig.axis.position_at() == pytest.approx(x_stop + v * v / (2 * A))
    assert rig.ask("/1 1").split()[3] == "IDLE"


def test_estop_stops_at_once(rig: Rig) -> None:
    rig.ask("/1 1 move vel 50000")
    rig.clock.advance(1.0)
    x = rig.axis.position_at()
    assert rig.ask("/1 1 estop").split()[3] == "IDLE"
    rig.clock.advance(5)
    assert rig.axis.position_at() == pytest.approx(x)


def test_home_clears_the_reference_warning_when_done(rig: Rig) -> None:
    assert rig.ask("/1 1 home").split()[3:5] == ["BUSY", "WR"]
    rig.clock.advance(0.5)
    assert rig.ask("/1 1 warnings").split()[-2:] == ["01", "WR"]
    rig.clock.advance(30)
    assert rig.ask("/1 1 get pos") == "@01 1 OK IDLE -- 0\r\n"
    assert rig.ask("/1 1 warnings").split()[-1] == "00"


def test_warnings_list_then_clear_keeps_what_cannot_be_cleared(rig: Rig) -> None:
    rig.ask("/1 1 move rel 5000")
    rig.ask("/1 1 move rel 5000")  # interrupts the first: NI
    assert rig.ask("/1 1 warnings").split()[-3:] == ["02", "WR", "NI"]
    assert rig.ask("/1 1 warnings clear").split()[-3:] == ["02", "WR", "NI"]
    assert rig.ask("/1 1 warnings").split()[-2:] == ["01", "WR"]


def test_highest_priority_flag_in_the_reply(rig: Rig) -> None:
    rig.axis.stall()
    assert rig.ask("/1 1").split()[4] == "FS"  # FS outranks WR
    assert rig.ask("/1 1 warnings").split()[-3:] == ["02", "FS", "WR"]


def test_obstacle_stops_the_move_where_it_is(rig: Rig) -> None:
    rig.axis.set_obstacle(105_000, flag="FE")
    rig.ask("/1 1 move abs 200000")
    rig.clock.advance(60)
    assert rig.ask("/1 1 get pos").split()[3:] == ["IDLE", "FE", "105000"]
    assert rig.axis.velocity_at() == 0
    rig.ask("/1 1 warnings clear")
    rig.ask("/1 1 move abs 90000")  # away from the obstacle: free
    rig.clock.advance(60)
    assert rig.ask("/1 1 get pos").split()[3:] == ["IDLE", "WR", "90000"]


def test_stall_and_limit_injection_stop_motion(rig: Rig) -> None:
    rig.ask("/1 1 move vel 30000")
    rig.clock.advance(1)
    rig.axis.hit_limit()
    x = rig.axis.position_at()
    rig.clock.advance(1)
    assert rig.axis.position_at() == x
    assert rig.ask("/1 1").split()[3:5] == ["IDLE", "WL"]


def test_alerts_only_with_comm_alert(rig: Rig) -> None:
    rig.ask("/1 1 move rel 1000")
    rig.clock.advance(5)
    assert rig.port.readline() == b""  # off by default
    assert rig.ask("/1 1 get comm.alert").split()[-1] == "DEVICEONLY"
    assert rig.ask("/1 0 set comm.alert 1").split()[2] == "OK"
    rig.ask("/1 1 move rel 1000")
    rig.clock.advance(5)
    assert rig.port.readline() == b"!01 1 IDLE WR\r\n"


def test_info_lines_follow_the_reply(rig: Rig) -> None:
    assert rig.ask("/1 0 09 help").startswith("@01 0 09 OK")
    assert rig.port.readline().startswith(b"#01 0 09 ")


def test_garbled_and_delayed_replies(rig: Rig) -> None:
    body = "1 1 get pos"
    rig.server.garble_next_reply()
    text, cs = rig.ask(f"/{body}:{lrc(body)}")[1:].rstrip("\r\n").rsplit(":", 1)
    assert cs != lrc(text)
    rig.server.delay_replies(0.4)
    assert rig.ask("/1 1 get pos") == ""  # later than the client's 0.2 s timeout
    rig.server.delay_replies(0)
    rig.port.timeout = 5.0  # a loaded machine may take longer than 0.4 s: wait for it
    assert rig.port.readline().startswith(b"@01 1 OK")  # the late reply arrives


@pytest.mark.parametrize("kind", ["tcp", "pty"])
def test_dropped_link_is_silent_or_closed(kind: str) -> None:
    server, port = _open(kind, ZaberAxisSim(VirtualClock()))
    try:
        server.drop_link()
        try:
            port.write(b"/1 1 get pos\n")
            got = port.readline()
        except serial.SerialException:
            got = b""
        assert got == b""
        if kind == "pty":  # the same tty answers again once the link is back
            server.restore_link()
            port.write(b"/1 1 get pos\n")
            assert port.readline().startswith(b"@01 1 OK")
    finally:
        port.close()
        server.stop()


def test_segments_in_metres_are_continuous(rig: Rig) -> None:
    rig.ask("/1 1 move rel 40000")
    rig.clock.advance(0.2)
    rig.ask("/1 1 move rel -20000")
    rig.clock.advance(20)
    segs = rig.axis.segments_m()
    for (t0, x0, v0, a, t1), nxt in itertools.pairwise(segs):
        assert t1 == pytest.approx(nxt[0])
        tau = t1 - t0
        assert x0 + v0 * tau + 0.5 * a * tau * tau == pytest.approx(nxt[1], abs=1e-12)
        assert v0 + a * tau == pytest.approx(nxt[2], abs=1e-12)
    assert math.isinf(segs[-1][4]) and segs[-1][2] == 0


def test_obstacle_below_stops_a_move_down_with_a_stall() -> None:
    clock = VirtualClock()
    axis = ZaberAxisSim(clock, AxisParams(start_position=100_000))
    axis.set_obstacle(95_000.5, flag="FS")
    assert axis.handle_line("/1 1 move vel -30000")[0].startswith("@01 1 OK BUSY")
    clock.advance(60)
    assert axis.position_at() == 95_000.5 and "FS" in axis.flags and not axis.is_busy()


def test_server_as_context_manager_frees_its_port() -> None:
    axis = ZaberAxisSim(VirtualClock())
    with ZaberTcpServer(axis) as server:
        port = serial.serial_for_url(server.url, timeout=0.2)
        port.write(b"/1 1 get pos\n")
        assert port.readline() == b"@01 1 OK IDLE WR 0\r\n"
        port.close()
    with pytest.raises(serial.SerialException):
        serial.serial_for_url(server.url, timeout=0.2)


@settings(max_examples=200, deadline=None)
@given(
    x=st.floats(-1e6, 1e6), v=st.floats(-2e5, 2e5), target=st.floats(-1e6, 1e6),
    vmax=st.floats(10, 1.5e5), accel=st.floats(1e3, 1e7),
)
def test_planned_moves_are_continuous_bounded_and_end_at_rest_on_target(
    x: float, v: float, target: float, vmax: float, accel: float
) -> None:
    plan = motion.plan_to(3.0, x, v, target, vmax, accel)
    assert plan[0][0] == 3.0
    assert plan[0][1] == pytest.approx(x, abs=1e-9) and plan[0][2] == pytest.approx(v, abs=1e-9)
    # rounding scales with the size of the problem
    tol_x = 1e-9 * max(1.0, abs(x), abs(target), v * v / accel)
    tol_v = 1e-9 * max(1.0, vmax, abs(v))
    for seg, nxt in itertools.pairwise(plan):
        x1, v1 = motion.state_in(seg, seg[4])
        assert seg[4] == nxt[0]
        dt = 4 * math.ulp(seg[4])  # a segment's duration is known to a few ulps of its end
        assert x1 == pytest.approx(nxt[1], abs=tol_x + max(vmax, abs(v)) * dt)
        assert v1 == pytest.approx(nxt[2], abs=tol_v + accel * dt)
        assert abs(seg[3]) in (0.0, accel)
        assert abs(seg[2]) <= max(vmax, abs(v)) * (1 + 1e-9)
    assert plan[-1][1:] == (target, 0.0, 0.0, math.inf)
