"""The simulated rig through the real drivers: endpoints, a whole pull, faults."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import grpc
import nidaqmx
import numpy as np
import pytest
import pyvisa
import serial
from nidaqmx.grpc_session_options import GrpcSessionOptions

from drivers.daq import DaqConfig, NiDaq
from drivers.fgen33500 import Generator33500, GeneratorConfig
from drivers.zaber import StageConfig, ZaberStage
from rig.errors import DaqBufferOverflow, LinkDown, StageStalled
from simulators.packing import STANDARD_GRAVITY, Pull
from simulators.simrig import SimRigConfig, SimulatedRig, driver_sections

V = 1e-4  # m/s: 6 mm of travel per minute, so the steady state comes in virtual seconds


@dataclass
class Bench:
    rig: SimulatedRig
    gen: Generator33500
    stage: ZaberStage
    daq: NiDaq
    sections: dict

    @property
    def block(self) -> int:
        """Samples of the pacing (force) channel in one virtual second."""
        return round(self.daq.actual_rate)

    def run(self, seconds: float) -> list:
        return [self.daq.read_block(self.block) for _ in range(round(seconds))]

    def home(self) -> None:
        self.stage.home()
        while self.stage.is_busy():  # the DAQ paces virtual time, as in a real run
            self.daq.read_block(self.block // 10)

    def pull(self, seconds: float) -> tuple[np.ndarray, Pull]:
        """Forces per block mean over a pull at V, and the pull the physics saw."""
        self.stage.move_velocity(V)
        blocks = self.run(seconds)
        pull = self.rig.physics.pull_at(self.rig.clock.now())
        assert pull is not None
        self.stage.stop()
        while self.stage.is_busy():
            self.daq.read_block(self.block // 10)
        return np.array([b.force.mean() for b in blocks]), pull


def _bench(config: SimRigConfig | None = None) -> Iterator[Bench]:
    with SimulatedRig(config) as rig:
        sections = driver_sections(rig.endpoints(), rig.config, sensors=("force", "lid"))
        gen = Generator33500(GeneratorConfig.from_dict(sections["generator"]))
        stage = ZaberStage(StageConfig.from_dict(sections["stage"]))
        daq = NiDaq(DaqConfig.from_dict(sections["daq"]))
        try:
            gen.configure()
            daq.start()
            yield Bench(rig, gen, stage, daq, sections)
        finally:
            daq.safe_state()
            gen.safe_state()
            gen.close()
            stage.safe_state()
            stage.close()


@pytest.fixture
def bench() -> Iterator[Bench]:
    yield from _bench()


# ---- (a) endpoints -------------------------------------------------------------------
def test_endpoints_have_the_documented_shape_and_each_answers() -> None:
    with SimulatedRig() as rig:
        ep = rig.endpoints()
        assert set(ep) == {"fgen", "stage", "stage_pty", "daq", "daq_channels"}
        assert ep["fgen"].startswith("TCPIP::127.0.0.1::") and ep["fgen"].endswith("::SOCKET")
        assert ep["stage"].startswith("socket://127.0.0.1:")
        assert ep["stage_pty"].startswith("/dev/pts/")
        assert ep["daq"].startswith("127.0.0.1:")
        assert ep["daq_channels"] == {"force": "cDAQ1Mod1/ai0", "lid": "cDAQ1Mod2/ai0",
                                      "accelerometer": "cDAQ1Mod3/ai0"}
        rm = pyvisa.ResourceManager("@py")
        res = rm.open_resource(ep["fgen"], read_termination="\n", timeout=1000)
        assert "33522B" in res.query("*IDN?")
        res.close()
        for url in (ep["stage"], ep["stage_pty"]):
            port = serial.serial_for_url(url, timeout=0.5)
            port.write(b"/1 1\n")
            assert port.readline().startswith(b"@01 1 OK IDLE")
            port.close()
        channel = grpc.insecure_channel(ep["daq"])
        with nidaqmx.Task("t", grpc_options=GrpcSessionOptions(channel, "t")) as t:
            t.ai_channels.add_ai_voltage_chan(ep["daq_channels"]["lid"], min_val=-10,
                                              max_val=10)
            t.timing.cfg_samp_clk_timing(100.0, samps_per_chan=10)
            t.start()
            volts = np.array(t.read(number_of_samples_per_channel=10))
        channel.close()
        expected = rig.config.lid.volts(np.array([rig.model.prepared().lid_height(
            rig.model.params)]))[0]
        assert np.all(np.abs(volts - expected) < 0.01)


def test_endpoints_need_a_running_rig_and_stop_frees_the_ports() -> None:
    rig = SimulatedRig()
    with pytest.raises(RuntimeError, match="start"):
        rig.endpoints()
    with rig:
        url = rig.endpoints()["stage"]
    with pytest.raises(serial.SerialException):
        serial.serial_for_url(url, timeout=0.2)


# ---- (b) a full pull at the driver level ---------------------------------------------
def test_a_full_pull_reaches_the_packing_models_steady_force(bench: Bench) -> None:
    rig, c = bench.rig, bench.rig.config
    tare = bench.daq.tare(bench.block)
    assert tare == pytest.approx(c.force.preload_n, abs=1e-5)  # the probe's preload
    max_vpp = bench.sections["generator"]["max_drive_vpp"]
    bench.gen.set_drive(max_vpp)
    bench.gen.output(True)
    bench.run(2)  # the generator is polled at block reads
    assert rig.physics.poll_drive().drive_at(rig.clock.now()).voltage == pytest.approx(
        rig.model.params.drive_voltage_max)
    bench.home()
    assert "WR" not in bench.stage.warnings()
    forces, pull = bench.pull(120)
    steady = rig.model.signals.steady_force(pull)
    assert pull.voltage == pytest.approx(rig.model.params.drive_voltage_max)
    assert pull.velocity == pytest.approx(V, rel=1e-3)
    # The force rises from zero, then settles on the model's steady value.
    assert abs(forces[0]) < 0.9 * forces[60:].mean()
    assert forces[60:].mean() == pytest.approx(steady, rel=0.03)
    assert steady == pytest.approx(rig.model.signals.model_drag(pull).total, rel=0.2)
    # Lid: the prepared packing's height through the non-linear sensor and its table.
    lid = bench.daq.read_block(bench.block).lid
    assert lid.mean() == pytest.approx(rig.model.prepared().lid_height(rig.model.params),
                                       abs=2e-6)
    # Safe state: outputs off, stage idle, the force relaxes after the stop.
    assert bench.gen.safe_state().confirmed
    assert not rig.fgen.channel_state(1).output_on and not rig.fgen.channel_state(2).output_on
    assert not rig.axis.is_busy()
    later = np.array([b.force.mean() for b in bench.run(60)])
    assert later[-1] < 0.5 * steady


def test_without_vibration_the_steady_drag_is_much_larger(bench: Bench) -> None:
    bench.daq.tare(bench.block)
    bench.home()
    quiet, p_quiet = bench.pull(90)
    bench.gen.set_drive(bench.sections["generator"]["max_drive_vpp"])
    bench.gen.output(True)
    loud, p_loud = bench.pull(90)
    sig = bench.rig.model.signals
    assert p_quiet.voltage == 0 and p_loud.voltage > 0
    assert quiet[45:].mean() == pytest.approx(sig.steady_force(p_quiet), rel=0.05)
    assert loud[45:].mean() == pytest.approx(sig.steady_force(p_loud), rel=0.03)
    assert quiet[45:].mean() > 10 * loud[45:].mean()


def test_the_accelerometer_reads_the_drive_only_when_on() -> None:
    with SimulatedRig() as rig:
        sections = driver_sections(rig.endpoints(), rig.config, sensors=("accel",))
        gen = Generator33500(GeneratorConfig.from_dict(sections["generator"]))
        gen.configure()
        with NiDaq(DaqConfig.from_dict(sections["daq"])) as daq:
            rate = daq.start()["accel"]
            off = daq.read_block(round(rate)).accel.rms
            gen.set_drive(sections["generator"]["max_drive_vpp"])
            gen.output(True)
            on = daq.read_block(round(rate)).accel.rms
        gen.safe_state()
        gen.close()
        expected = rig.model.accel_rms(400.0, rig.model.params.drive_voltage_max)
        assert expected == pytest.approx(0.35 * STANDARD_GRAVITY, rel=0.05)
        assert on == pytest.approx(math.hypot(expected, rig.model.params.accel_noise),
                                   rel=0.05)
        assert off == pytest.approx(rig.model.params.accel_noise, rel=0.1)


def test_a_half_drive_lands_between_off_and_full(bench: Bench) -> None:
    """Generator Vpp x amplifier gain -> the model's drive voltage, linearly."""
    half = bench.sections["generator"]["max_drive_vpp"] / 2
    bench.gen.set_drive(half)
    bench.gen.output(True)
    bench.run(1)
    d = bench.rig.physics.poll_drive().drive_at(bench.rig.clock.now())
    assert d.voltage == pytest.approx(bench.rig.model.params.drive_voltage_max / 2)
    bench.gen.output(False)
    bench.run(1)
    assert bench.rig.physics.poll_drive().drive_at(bench.rig.clock.now()).voltage == 0


# ---- (c) faults ------------------------------------------------------------------------
def test_an_overloaded_probe_reads_a_flat_line_at_the_cells_saturation(bench: Bench) -> None:
    """No typed error: the driver sees the bridge clipped, a constant at 1.5 x full scale."""
    tare = bench.daq.tare(bench.block)
    bench.rig.overload_force(50.0)
    force = bench.daq.read_block(bench.block).force
    sat = bench.rig.config.force.saturation_n
    assert np.ptp(force) == 0.0  # noise is gone: the output is clipped
    assert force[0] + tare == pytest.approx(sat, rel=1e-9)
    assert force[0] + tare > bench.rig.config.force.full_scale_n  # detectable: beyond range
    bench.rig.clear_overload()
    force = bench.daq.read_block(bench.block).force
    assert np.ptp(force) > 0 and abs(force.mean()) < 1e-4


def test_instrument_faults_pass_through_to_the_drivers(bench: Bench) -> None:
    bench.rig.stall_stage()
    with pytest.raises(StageStalled):
        bench.stage.check()
    bench.rig.daq_overflow_next_read()
    with pytest.raises(DaqBufferOverflow):
        bench.daq.read_block(10)
    bench.rig.drop_generator_link()
    with pytest.raises(LinkDown):
        bench.gen.set_drive(1.0)
    bench.rig.restore_generator_link()


# ---- coupling: compaction and the intruder -------------------------------------------
def test_a_fresh_packing_compacts_under_vibration_and_the_lid_sinks() -> None:
    for bench in _bench(SimRigConfig(preparation="fresh")):
        rig = bench.rig
        before = bench.daq.read_block(bench.block).lid.mean()
        bench.gen.set_drive(bench.sections["generator"]["max_drive_vpp"])
        bench.gen.output(True)
        blocks = [bench.daq.read_block(5 * bench.block) for _ in range(120)]  # 10 minutes
        history = rig.physics.poll_drive()
        (on,) = history.segments  # stamped when the command came, between two reads
        assert on.start == pytest.approx(blocks[0].start_s, abs=1e-6)
        after = blocks[-1].lid
        t_mid = rig.clock.now() - 2.5  # the middle of the last block
        assert after.mean() == pytest.approx(float(history.lid_height(t_mid)), abs=2e-6)
        assert before - after.mean() > 1e-3  # millimetres: a fresh packing sinks fast
        assert before == pytest.approx(float(history.lid_height(0.0)), abs=2e-6)


def test_a_bead_on_the_wire_adds_its_drag() -> None:
    forces = {}
    for bead in (None, 4e-3):
        for bench in _bench(SimRigConfig(bead_diameter_m=bead)):
            bench.daq.tare(bench.block)
            bench.home()
            f, pull = bench.pull(90)
            assert pull.bead_diameter == bead
            assert f[45:].mean() == pytest.approx(
                bench.rig.model.signals.steady_force(pull), rel=0.05)
            forces[bead] = f[45:].mean()
    assert forces[4e-3] > 1.5 * forces[None]
