"""The Zaber driver against the simulated stage, over TCP and a pty; vendor client too."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.roles import TranslationStage
from drivers.zaber import StageConfig, ZaberStage
from rig.errors import (
    ConfigError,
    InstrumentRefused,
    LinkDown,
    StageDriverDisabled,
    StageError,
    StageLimit,
    StageNotHomed,
    StageStalled,
)
from simulators.clock import VirtualClock
from simulators.zaber import (
    ACCEL_FACTOR,
    SPEED_FACTOR,
    AxisParams,
    ZaberAxisSim,
    ZaberPtyServer,
    ZaberTcpServer,
)

M = 0.047625e-6
A_M = 205 * ACCEL_FACTOR * M  # the simulator's default acceleration [m/s^2]


class Bench:
    def __init__(self, clock: VirtualClock, axis: ZaberAxisSim,
                 server: ZaberTcpServer | ZaberPtyServer, stage: ZaberStage) -> None:
        self.clock, self.axis, self.server, self.stage = clock, axis, server, stage

    def settle(self, timeout: float = 600) -> frozenset[str]:
        return self.stage.wait_idle(timeout, 0.5, sleep=self.clock.advance, now=self.clock.now)


def _bench(kind: str, start: int = 100_000) -> Bench:
    clock = VirtualClock()
    axis = ZaberAxisSim(clock, AxisParams(start_position=start))
    if kind == "tcp":
        server: ZaberTcpServer | ZaberPtyServer = ZaberTcpServer(axis)
        url = f"socket://127.0.0.1:{server.port}"
    else:
        server = ZaberPtyServer(axis)
        url = server.device_path
    server.start()
    stage = ZaberStage(StageConfig(port=url, reply_timeout_s=0.25))
    return Bench(clock, axis, server, stage)


@pytest.fixture(params=["tcp", "pty"])
def bench(request: pytest.FixtureRequest) -> Iterator[Bench]:
    b = _bench(request.param)
    yield b
    b.stage.close()
    b.server.stop()


@pytest.fixture
def tcp_bench() -> Iterator[Bench]:
    b = _bench("tcp")
    yield b
    b.stage.close()
    b.server.stop()


def test_the_driver_fills_the_role(bench: Bench) -> None:
    assert isinstance(bench.stage, TranslationStage)
    ident = bench.stage.identity()
    assert (ident.device_id, ident.serial, ident.firmware, ident.axis_count,
            ident.resolution) == (50081, 12345, "7.38", 1, 64)
    assert bench.stage.limits() == pytest.approx((0.0, 2_099_738 * M))


def test_home_then_an_hour_at_constant_velocity(bench: Bench) -> None:
    stage = bench.stage
    assert "WR" in stage.check()
    stage.home()
    assert stage.is_busy()
    bench.settle()
    assert stage.position() == 0.0 and stage.check() == frozenset()
    t0 = bench.clock.now()
    v = stage.move_velocity(1e-5)
    assert v == pytest.approx(344 * M / SPEED_FACTOR, rel=1e-12)  # data 344 on this stage
    bench.clock.advance(3600)
    t = bench.clock.now() - t0
    assert stage.is_busy()
    # V t, less the distance lost on the ramp, to within one microstep
    assert abs(stage.position() - v * (t - v / (2 * A_M))) <= M
    assert bench.axis.velocity_m() == pytest.approx(v, rel=1e-12)
    stage.stop()
    assert bench.settle() == {"NI"}  # interrupted by the stop, then cleared
    assert stage.check() == frozenset()
    assert bench.axis.velocity_at() == 0


def test_move_to_after_homing(tcp_bench: Bench) -> None:
    stage = tcp_bench.stage
    with pytest.raises(StageNotHomed, match="home"):
        stage.move_to(0.01)
    stage.home()
    tcp_bench.settle()
    commanded = stage.move_to(0.01)
    assert abs(commanded - 0.01) <= M / 2
    tcp_bench.settle()
    assert stage.position() == pytest.approx(commanded)
    with pytest.raises(ConfigError, match="outside the travel"):
        stage.move_to(0.2)


def test_velocity_out_of_range_is_a_config_error(tcp_bench: Bench) -> None:
    with pytest.raises(ConfigError, match="exceeds"):
        tcp_bench.stage.move_velocity(0.01)
    with pytest.raises(ConfigError, match="below one speed unit"):
        tcp_bench.stage.move_velocity(1e-9)
    assert tcp_bench.stage.move_velocity(0.0) == 0.0
    assert not any("move vel" in line for line in tcp_bench.axis.log)


def test_stall_is_typed_and_warnings_are_cleared(tcp_bench: Bench) -> None:
    stage = tcp_bench.stage
    stage.move_velocity(1e-4)
    tcp_bench.clock.advance(1)
    tcp_bench.axis.stall()
    with pytest.raises(StageStalled, match="FS"):
        stage.is_busy()
    assert tcp_bench.axis.log[-1].split(":")[0].endswith("warnings clear")
    assert "FS" not in tcp_bench.axis.flags


def test_limit_and_obstacle_are_typed(tcp_bench: Bench) -> None:
    stage = tcp_bench.stage
    stage.move_velocity(1e-4)
    tcp_bench.axis.hit_limit()
    with pytest.raises(StageLimit, match="WL"):
        stage.check()
    tcp_bench.axis.set_obstacle(110_000, flag="FE")
    stage.move_velocity(1e-3)
    with pytest.raises(StageLimit, match="FE"):
        tcp_bench.settle()
    assert tcp_bench.axis.position_at() == 110_000


def test_driver_disabled_is_typed(tcp_bench: Bench) -> None:
    tcp_bench.axis.disable_driver()
    with pytest.raises(StageDriverDisabled):
        tcp_bench.stage.move_velocity(1e-5)
    with pytest.raises(StageDriverDisabled, match="FD"):
        tcp_bench.stage.check()
    tcp_bench.axis.enable_driver()
    tcp_bench.stage.move_velocity(1e-5)


def test_other_faults_and_refusals(tcp_bench: Bench) -> None:
    tcp_bench.axis.stall(flag="FQ")  # encoder error: a fault with no narrower type
    with pytest.raises(StageError, match="FQ") as e:
        tcp_bench.stage.check()
    assert type(e.value) is StageError
    tcp_bench.axis.reject_next("AGAIN")
    with pytest.raises(InstrumentRefused, match=r"'get pos'.*AGAIN"):
        tcp_bench.stage.position()
    tcp_bench.stage.command("set maxspeed 1000")
    with pytest.raises(InstrumentRefused, match="BADDATA"):
        tcp_bench.stage.move_velocity(1e-3)


def test_wait_idle_times_out_on_virtual_time(tcp_bench: Bench) -> None:
    tcp_bench.stage.move_velocity(1e-5)
    with pytest.raises(StageError, match="still moving"):
        tcp_bench.stage.wait_idle(5, 1, sleep=tcp_bench.clock.advance, now=tcp_bench.clock.now)
    assert tcp_bench.clock.now() == pytest.approx(5, abs=1.01)


def test_estop_and_safe_state(tcp_bench: Bench) -> None:
    stage = tcp_bench.stage
    stage.move_velocity(1e-3)
    tcp_bench.clock.advance(2)
    stage.estop()
    assert not stage.is_busy()
    stage.move_velocity(1e-3)
    assert stage.safe_state().confirmed
    tcp_bench.clock.advance(1)
    assert not stage.is_busy()


def test_garbled_reply_is_discarded_then_resent(tcp_bench: Bench) -> None:
    tcp_bench.server.garble_next_reply()
    assert tcp_bench.stage.position() == pytest.approx(100_000 * M)
    assert [line.split()[2] for line in tcp_bench.axis.log[-2:]] == ["00", "01"]


def test_dropped_link_reconnects(bench: Bench) -> None:
    assert bench.stage.position() == pytest.approx(100_000 * M)
    bench.server.drop_link()
    bench.server.restore_link()
    assert bench.stage.position() == pytest.approx(100_000 * M)


def test_permanent_drop_is_link_down_and_safe_state_survives(bench: Bench) -> None:
    bench.stage.position()
    bench.server.drop_link()
    with pytest.raises(LinkDown, match=r"no reply to 'get pos' after reconnecting.*[Cc]heck"):
        bench.stage.position()
    report = bench.stage.safe_state()
    assert not report.confirmed and "stop not confirmed" in report.detail


def test_unopenable_port_is_link_down() -> None:
    stage = ZaberStage(StageConfig(port="/dev/nonexistent-zaber", reply_timeout_s=0.05))
    with pytest.raises(LinkDown, match=r"nonexistent-zaber.*cannot open"):
        stage.position()


def test_configured_acceleration_is_sent_on_open(tcp_bench: Bench) -> None:
    url = tcp_bench.stage.config.port
    stage = ZaberStage(StageConfig(port=url, accel_m_s2=0.1, reply_timeout_s=0.25))
    try:
        stage.open()
        assert tcp_bench.axis.accel == round(0.1 / M / ACCEL_FACTOR)
    finally:
        stage.close()


@pytest.fixture(scope="module")
def shared_bench() -> Iterator[Bench]:
    b = _bench("tcp", start=1_000_000)
    yield b
    b.stage.close()
    b.server.stop()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(speed=st.floats(1e-6, 5e-3), sign=st.sampled_from([1.0, -1.0]))
def test_any_velocity_quantises_within_one_unit_and_is_what_the_stage_does(
    shared_bench: Bench, speed: float, sign: float
) -> None:
    b = shared_bench
    v = sign * speed
    commanded = b.stage.move_velocity(v)
    unit = M / SPEED_FACTOR
    assert abs(commanded - v) <= unit / 2 + 1e-18
    b.clock.advance(0.2)  # past the ramp: 5 mm/s takes 0.08 s
    assert b.axis.velocity_m() == pytest.approx(commanded, rel=1e-12)
    b.stage.estop()
    b.stage.check()
    b.stage.command("set pos 1000000")  # back to mid-travel for the next example

