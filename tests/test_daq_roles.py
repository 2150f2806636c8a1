"""One NiDaq for every step: a subset of the sensors per start, tasks kept configured
across stop/start and rebuilt only where roles or rates differ, and each restarted task
counting its samples from its own start."""

from __future__ import annotations

import grpc
import nidaqmx
import nidaqmx.errors
import numpy as np
import pytest
from nidaqmx.constants import AcquisitionType
from nidaqmx.grpc_session_options import GrpcSessionOptions

from drivers.daq import DaqConfig, NiDaq
from rig.errors import ConfigError, DaqBufferOverflow, DaqError
from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer, DefaultSource, Sine

LID = {"physical_channel": "cDAQ1Mod2/ai0", "rate_hz": 2000.0,
       "volts": [0.0, 1.0, 3.0, 10.0], "metres": [0.010, 0.030, 0.040, 0.045]}


def config(address: str) -> DaqConfig:
    return DaqConfig.from_dict({
        "grpc_address": address,
        "force": {"physical_channel": "cDAQ1Mod1/ai0", "rate_hz": 2000.0,
                  "electrical_mv_per_v": [0.0, 2.0], "newtons": [0.0, 100.0]},
        "lid": dict(LID),
        "accel": {"physical_channel": "cDAQ1Mod3/ai0", "rate_hz": 2048.0,
                  "sensitivity_mv_per_g": 100.0},
    }, source="rig.yaml")


class Recording(DefaultSource):
    """DefaultSource that remembers what each read asked for."""

    def __init__(self) -> None:
        super().__init__(per_channel={"cDAQ1Mod1/ai0": Sine(0.8, 0.2, 4.0),
                                      "cDAQ1Mod2/ai0": Sine(2.0, 0.0),
                                      "cDAQ1Mod3/ai0": Sine(0.0, 1.5, 64.0)})
        self.asked: list[tuple[str, int, int, float]] = []

    def samples(self, physical_channel, kind, first_index, count, rate, start_s=0.0):
        self.asked.append((physical_channel, first_index, count, start_s))
        return super().samples(physical_channel, kind, first_index, count, rate, start_s)


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def source() -> Recording:
    return Recording()


@pytest.fixture
def server(clock, source):
    with DaqGrpcServer(clock, source) as srv:
        yield srv


@pytest.fixture
def daq(server):
    with NiDaq(config(server.address)) as d:
        yield d


def count(server: DaqGrpcServer, rpc: str) -> int:
    return server.calls.count(rpc)


def test_a_subset_of_roles_is_acquired_and_the_others_are_none(daq):
    rates = daq.start(roles=["lid"])
    assert rates == {"lid": 2000.0}
    assert daq.roles == ("lid",) and daq.actual_rate == 2000.0
    block = daq.read_block(200)
    assert block.force is None and block.accel is None
    np.testing.assert_allclose(block.lid, 0.035)
    assert block.duration_s == pytest.approx(0.1)
    with pytest.raises(DaqError, match="not being acquired"):
        daq.tare(10)


def test_the_first_role_listed_paces(daq):
    daq.start(roles=("accel", "lid"))
    assert daq.actual_rate == 2048.0 and daq.roles[0] == "accel"
    block = daq.read_block(2048)  # one second of the accelerometer
    assert block.duration_s == pytest.approx(1.0)
    assert block.lid.size == 2000 and block.accel.values.size == 2048


def test_stop_then_start_with_the_same_roles_reuses_the_tasks(server, daq, clock):
    daq.start(roles=("force", "lid"))
    daq.read_block(100)
    created, started = count(server, "CreateTask"), count(server, "StartTask")
    assert created == 2
    daq.stop()
    assert count(server, "StopTask") == 2 and count(server, "ClearTask") == 0
    with pytest.raises(DaqError, match="not acquiring"):
        daq.read_block(10)
    for _ in range(3):
        daq.start(roles=("force", "lid"))
        block = daq.read_block(100)
        assert block.start_s == 0.0  # each start counts from its own start
        daq.stop()
    assert count(server, "CreateTask") == created
    assert count(server, "StartTask") == started + 2 * 3
    assert count(server, "ClearTask") == 0


def test_a_start_with_other_roles_or_rates_rebuilds_only_what_differs(server, daq):
    daq.start(roles=("force", "lid"))
    daq.stop()
    daq.start(roles=("accel",))  # a third module: one new task, the others kept
    daq.stop()
    assert count(server, "CreateTask") == 3 and count(server, "ClearTask") == 0
    daq.start(roles=("force", "lid"))  # both still configured: reused
    daq.stop()
    assert count(server, "CreateTask") == 3
    rates = daq.start({"lid": 1000.0}, roles=("force", "lid"))  # the lid's rate differs
    assert rates["lid"] == 1000.0
    assert count(server, "CreateTask") == 4 and count(server, "ClearTask") == 1
    assert daq.read_block(2000).lid.size == 1000
    daq.stop()


def test_close_releases_every_task_and_the_driver_can_start_again(server, daq):
    daq.start(roles=("force",))
    daq.stop()
    daq.start(roles=("accel",))
    daq.close()
    assert count(server, "ClearTask") == 2 and not server.servicer.tasks
    daq.start(roles=("lid",))
    assert daq.read_block(10).lid.size == 10
    daq.safe_state()
    assert not server.servicer.tasks


def test_a_restarted_task_tells_the_source_its_own_start_time(daq, source, clock):
    daq.start(roles=("lid",))
    daq.read_block(2000)  # 1 s
    daq.stop()
    clock.advance(5.0)  # an operator's pause, say
    t_restart = clock.now()
    daq.start(roles=("lid",))
    daq.read_block(500)
    daq.read_block(500)
    lid = [a for a in source.asked if a[0] == "cDAQ1Mod2/ai0"]
    assert lid[0] == ("cDAQ1Mod2/ai0", 0, 2000, 0.0)
    assert lid[1] == ("cDAQ1Mod2/ai0", 0, 500, t_restart)
    assert lid[2] == ("cDAQ1Mod2/ai0", 500, 500, t_restart)
    assert t_restart == pytest.approx(6.0)


def test_roles_must_be_configured_and_already_acquiring_is_refused(server, daq):
    with pytest.raises(ConfigError, match="configured sensors"):
        daq.start(roles=("pressure",))
    with pytest.raises(ConfigError):
        daq.start(roles=())
    lid_only = NiDaq(DaqConfig.from_dict({"grpc_address": server.address, "lid": dict(LID)}))
    with lid_only, pytest.raises(ConfigError, match="configured sensors"):
        lid_only.start(roles=("force",))
    daq.start(roles=("lid",))
    with pytest.raises(DaqError, match="already acquiring"):
        daq.start(roles=("force",))


def test_the_server_follows_daqmx_on_start_and_stop(server):
    """Start of a running task is -200479; Stop of a stopped one is fine; a restart reads
    from an empty buffer and index 0 again, through the real nidaqmx client."""
    ch = grpc.insecure_channel(server.address)
    try:
        with nidaqmx.Task("t", grpc_options=GrpcSessionOptions(ch, "t")) as t:
            t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
            t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
            with pytest.raises(nidaqmx.errors.DaqError) as err:
                t.start()
            assert err.value.error_code == -200479
            t.read(number_of_samples_per_channel=10)
            t.stop()
            t.stop()
            t.start()
            assert server.servicer.tasks["t"].read_pos == 0
            assert len(t.read(number_of_samples_per_channel=5)) == 5
    finally:
        ch.close()


def test_buffer_s_sizes_every_task_so_long_blocks_do_not_overflow(server):
    data = {"grpc_address": server.address, "buffer_s": 30.0,
            "lid": dict(LID, rate_hz=100.0),
            "force": {"physical_channel": "cDAQ1Mod1/ai0", "rate_hz": 2000.0,
                      "electrical_mv_per_v": [0.0, 2.0], "newtons": [0.0, 100.0]}}
    daq = NiDaq(DaqConfig.from_dict(data))
    with daq:
        daq.start()
        assert server.servicer.tasks["sonorig-cDAQ1Mod2"].input_buffer_size == 3000
        assert daq.read_block(round(20 * daq.actual_rate)).lid.size == 2000  # 20 s
    with NiDaq(DaqConfig.from_dict({**data, "buffer_s": None})) as auto:
        auto.start()  # DAQmx's automatic 1 kS at 100 S/s: 10 s of lid at most
        with pytest.raises(DaqBufferOverflow):
            auto.read_block(round(20 * auto.actual_rate))
