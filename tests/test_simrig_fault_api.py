"""The faults a fault matrix injects, each through `SimulatedRig` and seen through the
real drivers as its documented outcome (see also tests/test_simrig_faults.py), and the
safe state of each driver bounded in wall time when its instrument is gone."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from drivers.daq import DaqConfig, NiDaq
from drivers.daq import nidaq as nidaq_module
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.zaber import StageConfig, ZaberStage
from rig.errors import ForceOverload, LinkDown
from simulators.simrig import SimulatedRig, driver_sections
from tests.test_daq_link_recovery import bounded, link_down
from tests.test_simrig import Bench, _bench

M1_KG, M2_KG = 0.2, 0.5  # protocols/rigs/sim.yaml: the tension limit is (M2 - M1) g
TENSION_LIMIT_N = (M2_KG - M1_KG) * 9.80665


@pytest.fixture
def bench() -> Iterator[Bench]:
    yield from _bench()


def timed(call: Callable[[], object]) -> tuple[float, object]:
    t0 = time.monotonic()
    result = call()
    return time.monotonic() - t0, result


# ---- each instrument's link drops and comes back ---------------------------------------
@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
def test_a_daq_link_drop_is_link_down_and_recovers_on_restore(rig: SimulatedRig, monkeypatch,
                                                              silent) -> None:
    # A silent server is noticed when the read's deadline passes: keep it short here.
    monkeypatch.setattr(nidaq_module, "READ_MARGIN_S", 0.3)
    s = driver_sections(rig.endpoints(), rig.config, sensors=("force", "lid"))
    daq = NiDaq(DaqConfig.from_dict({**s["daq"], "timeout_s": 0.2}))
    try:
        daq.start()
        rig.drop_daq_link(silent=silent)
        bounded(lambda: link_down(daq.read_block, 10))  # not for ever
        rig.restore_daq_link()
        daq.start()  # what the engine's suspension probes: at once
        assert daq.read_block(100).force.size == 100
        assert sorted(rig.world().daq.running) == ["sonorig-cDAQ1Mod1", "sonorig-cDAQ1Mod2"]
    finally:
        rig.restore_daq_link()
        bounded(daq.safe_state)


def test_a_restarted_daq_server_is_link_down_then_recovered(bench: Bench) -> None:
    bench.rig.restart_daq_server()
    assert bench.rig.world().daq.tasks == ()
    with pytest.raises(LinkDown, match="restarted"):
        bench.daq.read_block(10)
    bench.daq.stop()
    bench.daq.start()
    assert bench.daq.read_block(bench.block).lid.size > 0


def test_generator_and_stage_links_drop_and_recover(bench: Bench) -> None:
    bench.rig.drop_generator_link()
    with pytest.raises(LinkDown):
        bench.gen.set_drive(1.0)
    bench.rig.restore_generator_link()
    assert bench.gen.set_drive(1.0).channels[0].amplitude_vpp == 1.0
    bench.rig.drop_stage_link()
    with pytest.raises(LinkDown):
        bench.stage.position()
    bench.rig.restore_stage_link()
    assert bench.stage.position() > 0


# ---- the packing's faults, seen in the samples ------------------------------------------
def test_a_tension_overload_reads_above_the_limit_with_no_driver_error() -> None:
    """Between (M2 - M1) g and the probe's range only the engine's interlock can tell."""
    with SimulatedRig() as rig:
        s = driver_sections(rig.endpoints(), rig.config, sensors=("force",))
        s["daq"]["force"]["range_n"] = rig.config.force.full_scale_n
        with NiDaq(DaqConfig.from_dict(s["daq"])) as daq:
            rate = round(daq.start()["force"])
            daq.tare(rate)
            rig.overload_force(TENSION_LIMIT_N + 1.0)
            force = daq.read_block(rate).force  # no ForceOverload: below the range
            assert TENSION_LIMIT_N < float(np.mean(force)) < rig.config.force.full_scale_n
            rig.overload_force(rig.config.force.full_scale_n)  # at the range: typed
            with pytest.raises(ForceOverload):
                daq.read_block(rate)


def test_a_sagging_amplifier_shakes_the_packing_less() -> None:
    with SimulatedRig() as rig:
        s = driver_sections(rig.endpoints(), rig.config, sensors=("accel",))
        gen = Generator33500(GeneratorConfig.from_dict(s["generator"]))
        with gen, NiDaq(DaqConfig.from_dict(s["daq"])) as daq:
            gen.configure()
            gen.set_drive(gen.config.max_drive_vpp)
            gen.output(True)
            rate = round(daq.start()["accel"])
            full = daq.read_block(rate).accel.rms_g
            rig.sag_amplifier(0.3)
            sagged = daq.read_block(rate).accel.rms_g
            assert sagged == pytest.approx(0.3 * full, rel=0.1)
            assert rig.world().generator.outputs[0].amplitude_vpp == gen.config.max_drive_vpp


def test_a_knocked_lid_steps_the_lid_height(bench: Bench) -> None:
    before = float(np.mean(bench.daq.read_block(bench.block).lid))
    bench.rig.knock_lid(1e-3)
    after = float(np.mean(bench.daq.read_block(bench.block).lid))
    assert after - before == pytest.approx(1e-3, rel=0.05)


# ---- each driver's safe state, with its instrument gone ---------------------------------
@pytest.fixture
def rig() -> Iterator[SimulatedRig]:
    with SimulatedRig() as r:
        yield r


def test_generator_safe_state_is_bounded_when_it_does_not_answer(rig: SimulatedRig) -> None:
    s = driver_sections(rig.endpoints(), rig.config)
    gen = Generator33500(GeneratorConfig.from_dict(s["generator"]))  # 2 s reply time-out
    try:
        gen.configure()
        gen.output(True)
        rig.drop_generator_link()
        seconds, ok = timed(gen.safe_state)
        assert ok.confirmed is False and seconds < 0.5
        rig.restore_generator_link()
        gen.output(True)
        rig.delay_generator_replies(5.0)  # hung: replies never come in time
        seconds, ok = timed(gen.safe_state)
        assert ok.confirmed is False and seconds < 1.8  # two short tries, not two 2 s time-outs
        rig.delay_generator_replies(0)
        assert gen.safe_state().confirmed and gen.settings().channels[0].amplitude_vpp > 0
    finally:
        rig.delay_generator_replies(0)
        gen.close()


def test_stage_safe_state_is_bounded_when_it_does_not_answer(rig: SimulatedRig) -> None:
    s = driver_sections(rig.endpoints(), rig.config)
    stage = ZaberStage(StageConfig.from_dict({**s["stage"], "reply_timeout_s": 0.1}))
    try:
        stage.move_velocity(1e-4)
        rig.drop_stage_link()
        seconds, why = timed(stage.safe_state)
        assert not why.confirmed and seconds < 1.5
        rig.restore_stage_link()
        rig.delay_stage_replies(0.5)  # past both tries of 0.1 s
        seconds, why = timed(stage.safe_state)
        assert not why.confirmed and seconds < 1.5
    finally:
        rig.delay_stage_replies(0)
        stage.close()


@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
def test_daq_safe_state_is_bounded_when_the_server_is_gone(rig: SimulatedRig, silent) -> None:
    s = driver_sections(rig.endpoints(), rig.config)
    daq = NiDaq(DaqConfig.from_dict(s["daq"]))
    daq.start()
    rig.drop_daq_link(silent=silent)
    seconds, why = bounded(daq.safe_state)
    assert not why.confirmed and seconds < 1.0
    assert len(rig.world().daq.running) == 3  # the truth: nothing reached the server
    rig.restore_daq_link()
    assert daq.safe_state().confirmed and rig.world().safe


def test_a_serial_stage_whose_device_went_away_is_link_down() -> None:
    """A pty (a USB adapter unplugged, on hardware) fails in termios, not in OSError."""
    rig = SimulatedRig().start()
    s = driver_sections(rig.endpoints(), rig.config, stage_via_pty=True)
    stage = ZaberStage(StageConfig.from_dict({**s["stage"], "reply_timeout_s": 0.1}))
    try:
        assert stage.position() > 0
        rig.stop()  # the device side of the serial line is gone
        with pytest.raises(LinkDown, match="cannot open the port"):
            stage.position()
        assert "not confirmed" in stage.safe_state().detail
    finally:
        stage.close()
        rig.stop()
