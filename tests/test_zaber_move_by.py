"""Distance pulls on the stage: `move_by` sets maxspeed to V's speed data and moves
relative; positioning moves (home, move_to) set maxspeed back first."""

from __future__ import annotations

import pytest

from drivers.zaber import StageConfig, ZaberStage
from rig.errors import ConfigError, LinkDown
from simulators.clock import VirtualClock
from simulators.zaber import AxisParams, ZaberAxisSim, ZaberTcpServer, lrc
from simulators.zaber.motion import state_at
from simulators.zaber.protocol import format_reply
from tests.test_zaber_protocol import stage_with

M = 0.047625e-6
SPEED_FACTOR = 1.6384


def cmd(msg_id: int, words: str) -> bytes:
    """The command line as the manual frames it (the simulator's own checksum code)."""
    body = f"1 1 {msg_id:02d} {words}"
    return f"/{body}:{lrc(body)}\n".encode()


def ok(msg_id: int, data: str = "0", busy: bool = False) -> list[bytes]:
    return [format_reply(1, 1, msg_id, True, busy, "--", data, checksummed=True).encode()]


def test_transcript_move_by_then_move_to_restores_the_devices_maxspeed() -> None:
    stage, port = stage_with([
        (cmd(0, "get pos"), ok(0, "1000")),
        (cmd(1, "get limit.min"), ok(1, "0")),
        (cmd(2, "get limit.max"), ok(2, "2099737")),
        (cmd(3, "get maxspeed"), ok(3, "230000")),
        (cmd(4, "set maxspeed 344"), ok(4)),
        (cmd(5, "move rel 20997"), ok(5, busy=True)),
        # move_to: limits, warnings, then maxspeed back, then the move
        (cmd(6, "get limit.min"), ok(6, "0")),
        (cmd(7, "get limit.max"), ok(7, "2099737")),
        (cmd(8, "warnings"), ok(8, "00")),
        (cmd(9, "set maxspeed 230000"), ok(9)),
        (cmd(10, "move abs 1000"), ok(10, busy=True)),
        (cmd(11, "home"), ok(11, busy=True)),  # already restored: no set
    ])
    v = stage.move_by(1e-3, 1e-5)
    assert v == pytest.approx(344 * M / SPEED_FACTOR, rel=1e-12)
    assert abs(v - 1e-5) <= M / SPEED_FACTOR / 2
    assert stage.move_to(1000 * M) == pytest.approx(1000 * M)
    stage.home()
    assert port.script == []


def test_transcript_a_configured_positioning_speed_is_set_before_home() -> None:
    stage, port = stage_with([
        (cmd(0, "set maxspeed 34402"), ok(0)),
        (cmd(1, "home"), ok(1, busy=True)),
        (cmd(2, "home"), ok(2, busy=True)),
    ])
    stage.config = StageConfig(port="loop://", reply_timeout_s=0.05,
                               positioning_velocity_m_s=1e-3)
    stage.home()
    stage.home()
    assert port.script == []
    assert 34402 == round(1e-3 / M * SPEED_FACTOR)


@pytest.fixture
def sim():
    clock = VirtualClock()
    axis = ZaberAxisSim(clock, AxisParams(start_position=100_000))
    server = ZaberTcpServer(axis)
    server.start()
    stage = ZaberStage(StageConfig(port=f"socket://127.0.0.1:{server.port}",
                                   reply_timeout_s=0.25))
    stage.home()
    settle(clock, stage)
    stage.move_to(0.01)
    settle(clock, stage)
    yield clock, axis, server, stage
    stage.close()
    server.stop()


def settle(clock: VirtualClock, stage: ZaberStage) -> frozenset[str]:
    return stage.wait_idle(3600, 0.5, sleep=clock.advance, now=clock.now)


@pytest.mark.parametrize("distance,v", [(1e-3, 1e-5), (-2e-4, 3.3e-6), (5e-3, 1e-3)])
def test_on_the_simulator_the_stage_travels_the_distance_at_the_commanded_speed(
        sim, distance, v) -> None:
    clock, axis, _, stage = sim
    start = stage.position()
    device_maxspeed = axis.maxspeed
    commanded = stage.move_by(distance, v)
    assert axis.maxspeed == stage.speed_data(v)
    assert abs(commanded - v) <= M / SPEED_FACTOR / 2 + 1e-18
    # Half-way the axis cruises at the commanded speed, in the distance's direction.
    t_half = clock.now() + abs(distance) / commanded / 2
    _, vel = state_at(axis.segments, t_half)
    assert vel * M == pytest.approx(commanded * (1 if distance > 0 else -1), rel=1e-9)
    settle(clock, stage)
    assert stage.position() == pytest.approx(start + round(distance / M) * M, abs=1e-12)
    stage.move_to(start)
    assert axis.maxspeed == device_maxspeed
    settle(clock, stage)
    assert stage.position() == pytest.approx(start, abs=1e-12)


def test_move_by_refuses_what_the_stage_cannot_do(sim) -> None:
    _, axis, _, stage = sim
    with pytest.raises(ConfigError, match="outside the travel"):
        stage.move_by(1.0, 1e-5)
    with pytest.raises(ConfigError, match=r"must be in \(0"):
        stage.move_by(1e-3, 1.0)
    with pytest.raises(ConfigError, match="below one speed unit"):
        stage.move_by(1e-3, 1e-9)
    with pytest.raises(ConfigError, match="below one microstep"):
        stage.move_by(1e-9, 1e-5)
    assert not axis.is_busy()


def test_a_relative_move_is_never_resent_after_a_lost_reply(sim) -> None:
    _, axis, server, _ = sim
    # A short reply time-out: the lost reply costs two of them of wall time.
    stage = ZaberStage(StageConfig(port=f"socket://127.0.0.1:{server.port}",
                                   reply_timeout_s=0.05))
    stage.position()
    sent = []
    real = axis.handle_line

    def drop_after_move(line: str) -> list[str]:
        out = real(line)
        if "move rel" in line:
            sent.append(line)
            server.garble_next_reply()  # the reply to the move is lost
        return out

    axis.handle_line = drop_after_move  # type: ignore[method-assign]
    with pytest.raises(LinkDown, match="not resent"):
        stage.move_by(1e-3, 1e-5)
    assert len(sent) == 1 and axis.is_busy()
    stage.close()


def test_a_faster_constant_velocity_move_after_a_distance_pull_is_not_refused(sim) -> None:
    clock, axis, _, stage = sim
    device_maxspeed = axis.maxspeed
    stage.move_by(1e-4, 1e-6)
    settle(clock, stage)
    assert axis.maxspeed == stage.speed_data(1e-6)
    assert stage.move_velocity(1e-4) == pytest.approx(1e-4, rel=1e-3)
    assert axis.maxspeed == device_maxspeed
    stage.stop()
    settle(clock, stage)
    stage.move_by(1e-4, 1e-4)
    settle(clock, stage)
    assert stage.move_velocity(-1e-6) < 0  # slower than maxspeed: left as it is
    assert axis.maxspeed == stage.speed_data(1e-4)
