"""Every fault the simulated rig can inject, driven through `SimulatedRig` and seen
through the real drivers as the typed error of `rig.errors`; and what an operator
changes between runs (intruder, depth) reaching the physics of later pulls."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from drivers.daq import DaqConfig, NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.fgen33500.replies import GarbledReply
from drivers.zaber import StageConfig, ZaberStage
from rig.errors import (
    DaqBufferOverflow,
    DaqTimeout,
    ForceOverload,
    InstrumentError,
    LinkDown,
    StageDriverDisabled,
    StageLimit,
    StageStalled,
)
from simulators.simrig import SimulatedRig, driver_sections
from tests.test_simrig import Bench, _bench

V = 1e-4


@pytest.fixture
def bench() -> Iterator[Bench]:
    yield from _bench()


@pytest.fixture
def quick(bench: Bench) -> Iterator[tuple[Generator33500, ZaberStage]]:
    """A generator and a stage driver with short reply time-outs (20 and 50 ms), so a
    withheld reply costs little wall time."""
    gen = Generator33500(GeneratorConfig.from_dict({**bench.sections["generator"],
                                                    "timeout": "20 ms"}))
    stage = ZaberStage(StageConfig.from_dict({**bench.sections["stage"],
                                              "reply_timeout_s": 0.05}))
    gen.configure()
    stage.position()
    yield gen, stage
    bench.rig.delay_generator_replies(0)
    bench.rig.delay_stage_replies(0)
    gen.close()
    stage.close()


def test_stage_driver_disabled_refuses_moves_and_shows_in_check(bench: Bench) -> None:
    bench.stage.move_velocity(V)
    bench.run(1)
    bench.rig.disable_stage_driver()
    with pytest.raises(StageDriverDisabled):  # motion stopped at once, FD shows
        bench.stage.is_busy()
    with pytest.raises(StageDriverDisabled, match="driver is disabled"):
        bench.stage.check()
    with pytest.raises(StageDriverDisabled, match="refused"):
        bench.stage.move_velocity(V)
    bench.rig.enable_stage_driver()
    assert bench.stage.move_velocity(V) > 0
    assert bench.stage.is_busy()


def test_stall_and_limit_through_the_rig(bench: Bench) -> None:
    bench.stage.move_velocity(V)
    bench.run(1)
    bench.rig.stall_stage()
    with pytest.raises(StageStalled):
        bench.stage.is_busy()
    bench.stage.move_velocity(V)
    bench.rig.hit_stage_limit()
    with pytest.raises(StageLimit):
        bench.stage.is_busy()


def test_generator_reply_delay_is_link_down_and_recovers(bench: Bench, quick) -> None:
    gen, _ = quick
    bench.rig.delay_generator_replies(0.1)
    with pytest.raises(LinkDown, match="does not answer"):
        gen.settings()
    bench.rig.delay_generator_replies(0)
    assert gen.settings().frequency == pytest.approx(bench.sections["generator"]
                                                     .get("frequency_hz", 400.0))


def test_generator_garbled_reply_is_a_typed_error_then_recovers(bench: Bench) -> None:
    bench.rig.garble_generator_reply()
    with pytest.raises(GarbledReply) as err:
        bench.gen.settings()
    assert isinstance(err.value, InstrumentError)
    assert bench.gen.settings().frequency > 0


def test_stage_reply_delay_is_link_down_and_recovers(bench: Bench, quick) -> None:
    _, stage = quick
    bench.rig.delay_stage_replies(0.2)
    with pytest.raises(LinkDown, match="after reconnecting"):
        stage.position()
    bench.rig.delay_stage_replies(0)
    assert stage.position() == pytest.approx(bench.stage.position())


def test_stage_garbled_replies_are_resent_once_then_link_down(bench: Bench, quick) -> None:
    _, stage = quick
    here = stage.position()
    bench.rig.garble_stage_replies(1)  # discarded, the command resent: no error
    assert stage.position() == here
    bench.rig.garble_stage_replies(2)  # the resend's reply is garbled too
    with pytest.raises(LinkDown):
        stage.position()
    assert stage.position() == here


def test_daq_overflow_timeout_overload_and_lost_link(bench: Bench) -> None:
    bench.rig.daq_overflow_next_read()
    with pytest.raises(DaqBufferOverflow):
        bench.daq.read_block(10)
    bench.daq.stop()
    bench.daq.start()
    bench.rig.daq_timeout_next_read(partial=7)
    with pytest.raises(DaqTimeout) as err:
        bench.daq.read_block(100)
    assert err.value.samples_read == 7
    bench.daq.close()
    # The load cell's own range (the rig config names it; the sections leave it out).
    probe = NiDaq(DaqConfig.from_dict({**bench.sections["daq"], "force": {
        **bench.sections["daq"]["force"], "range_n": bench.rig.config.force.full_scale_n}}))
    with probe:
        probe.start()
        bench.rig.overload_force(50.0)
        with pytest.raises(ForceOverload) as over:
            probe.read_block(100)
        assert over.value.block.force.size == 100
        bench.rig.clear_overload()
        assert probe.read_block(100).force.size == 100
    bench.daq.start()
    bench.rig.drop_stage_link()
    with pytest.raises(LinkDown):
        bench.stage.position()
    bench.rig.restore_stage_link()
    assert bench.stage.position() > 0
    bench.rig.daq.drop()
    with pytest.raises(LinkDown):
        bench.daq.read_block(10)


def _steady(bench: Bench, seconds: int = 60) -> tuple[float, object]:
    f, pull = bench.pull(seconds)
    return float(np.mean(f[seconds // 2:])), pull


def test_mounting_a_bead_and_changing_depth_affect_the_next_pulls_only(bench: Bench) -> None:
    bench.daq.tare(bench.block)
    bench.home()
    wire, p_wire = _steady(bench)
    assert p_wire.bead_diameter is None and p_wire.depth == bench.rig.config.depth_m
    bench.rig.mount_intruder(4e-3)
    # The last pull, looked up again, kept its wire: mounting acts from now on.
    assert bench.rig.physics.pull_at(p_wire.start).bead_diameter is None
    bead, p_bead = _steady(bench)
    assert p_bead.bead_diameter == 4e-3
    assert bead == pytest.approx(bench.rig.model.signals.steady_force(p_bead), rel=0.05)
    assert bead > 1.5 * wire
    bench.rig.mount_intruder(None)
    bench.rig.set_depth(2 * bench.rig.config.depth_m)
    deep, p_deep = _steady(bench)
    assert p_deep.bead_diameter is None and p_deep.depth == 2 * bench.rig.config.depth_m
    assert deep == pytest.approx(bench.rig.model.signals.steady_force(p_deep), rel=0.05)
    assert deep > 1.2 * wire
    assert bench.rig.physics.intruder == (None, 2 * bench.rig.config.depth_m)
    with pytest.raises(ValueError):
        bench.rig.mount_intruder(-1.0)
    with pytest.raises(ValueError):
        bench.rig.set_depth(0.0)


def test_one_daq_switches_roles_on_the_simulated_rig() -> None:
    """Preparation (lid only), then a pull (force + lid) with accelerometer snapshots on
    a second driver reusing its task: the engine's pattern."""
    with SimulatedRig() as rig:
        ep = rig.endpoints()
        s = driver_sections(ep, rig.config)
        daq = NiDaq(DaqConfig.from_dict(s["daq"]))
        snap = NiDaq(DaqConfig.from_dict(s["daq"]))
        try:
            rate = daq.start(roles=("lid",))["lid"]
            assert daq.read_block(round(rate)).force is None
            daq.stop()
            rate = daq.start(roles=("force", "lid"))["force"]
            for _ in range(3):
                a = snap.start(roles=("accel",))["accel"]
                assert snap.read_block(round(a / 10)).accel.values.size == round(a / 10)
                snap.stop()
                block = daq.read_block(round(rate))
                assert block.lid is not None and block.force is not None
            assert rig.daq.calls.count("CreateTask") == 3  # lid, force, accel: once each
        finally:
            daq.safe_state()
            snap.safe_state()
