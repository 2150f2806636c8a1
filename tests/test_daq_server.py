"""The simulated NI gRPC device server, driven by the real, unmodified `nidaqmx` client."""

from __future__ import annotations

import time

import grpc
import nidaqmx
import nidaqmx.errors
import numpy as np
import pytest
from nidaqmx.constants import (
    READ_ALL_AVAILABLE,
    AccelUnits,
    AcquisitionType,
    BridgeElectricalUnits,
    BridgePhysicalUnits,
    BridgeUnits,
    ForceUnits,
)
from nidaqmx.grpc_session_options import GrpcSessionOptions
from nidaqmx.stream_readers import AnalogMultiChannelReader

from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer, DefaultSource, Sine

G = 9.80665


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def server(clock):
    source = DefaultSource(per_channel={
        "cDAQ1Mod2/ai0": Sine(2.0, 0.0),  # lid: 2 V flat
        "cDAQ1Mod2/ai1": Sine(-1.0, 0.0),
        "cDAQ1Mod1/ai0": Sine(1.0, 0.0),  # bridge: 1 mV/V flat
        "cDAQ1Mod1/ai1": Sine(0.5, 0.0),
        "cDAQ1Mod3/ai0": Sine(0.0, 2.0, 100.0),  # accel: 2 g at 100 Hz
    })
    with DaqGrpcServer(clock, source) as srv:
        yield srv


@pytest.fixture
def channel(server):
    ch = grpc.insecure_channel(server.address)
    yield ch
    ch.close()


def task(channel, name="t"):
    return nidaqmx.Task(name, grpc_options=GrpcSessionOptions(channel, name))


def test_continuous_voltage_task_issues_the_documented_rpcs(server, channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0:1", min_val=-10, max_val=10)
        t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
        t.start()
        data = np.zeros((2, 50))
        reader = AnalogMultiChannelReader(t.in_stream)
        assert reader.read_many_sample(data, 50, timeout=1.0) == 50
        t.stop()
    calls = server.calls
    assert calls[:4] == ["GetSystemInfoAttributeUInt32"] * 3 + ["CreateTask"]
    for name in ("GetTaskAttributeString", "CreateAIVoltageChan", "CfgSampClkTiming",
                 "StartTask", "GetReadAttributeUInt32", "ReadAnalogF64", "StopTask",
                 "ClearTask"):
        assert name in calls
    assert calls.index("StartTask") < calls.index("ReadAnalogF64") < calls.index("StopTask")
    assert calls[-1] == "ClearTask"
    # The flat reply grouped by channel lands as rows, one per channel.
    np.testing.assert_allclose(data[0], 2.0)
    np.testing.assert_allclose(data[1], -1.0)


def test_task_read_and_attributes_through_the_client(channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai1")
        t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
        assert t.name == "t"
        assert t.in_stream.input_buf_size == 10_000
        t.in_stream.input_buf_size = 5_000
        assert t.in_stream.input_buf_size == 5_000
        t.start()
        values = t.read(number_of_samples_per_channel=4)
        assert np.asarray(values).shape == (2, 4)
        assert values[1] == pytest.approx([-1.0] * 4)
        assert t.read(READ_ALL_AVAILABLE) == [[], []]  # the clock has not moved on


@pytest.mark.parametrize(("module", "kind", "requested", "actual"), [
    ("cDAQ1Mod1/ai0", "bridge", 1000.0, 50_000 / 31),  # slowest allowed
    ("cDAQ1Mod1/ai0", "bridge", 2000.0, 2000.0),
    ("cDAQ1Mod1/ai0", "bridge", 2100.0, 50_000 / 23),
    ("cDAQ1Mod3/ai0", "accel", 10_000.0, 51_200 / 5),
    ("cDAQ1Mod3/ai0", "accel", 51_200.0, 51_200.0),
    ("cDAQ1Mod2/ai0", "voltage", 1000.0, 1000.0),
    ("cDAQ1Mod2/ai0", "voltage", 3000.0, 80e6 / 26_666),
])
def test_rates_are_coerced_as_the_modules_allow(channel, module, kind, requested, actual):
    with task(channel) as t:
        add = {"bridge": lambda: t.ai_channels.add_ai_bridge_chan(module),
               "accel": lambda: t.ai_channels.add_ai_accel_chan(module, current_excit_val=0.002),
               "voltage": lambda: t.ai_channels.add_ai_voltage_chan(module)}[kind]
        add()
        t.timing.cfg_samp_clk_timing(requested, sample_mode=AcquisitionType.CONTINUOUS)
        assert t.timing.samp_clk_rate == pytest.approx(actual, rel=1e-12)


def test_rate_above_the_module_maximum_is_refused(channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
        with pytest.raises(nidaqmx.errors.DaqError) as err:
            t.timing.cfg_samp_clk_timing(200_000.0)
        assert err.value.error_code == -200077


def test_all_channel_kinds_scale_as_daqmx(channel):
    with task(channel, "force") as f, task(channel, "acc") as a, task(channel, "br") as b:
        f.ai_channels.add_ai_force_bridge_two_point_lin_chan(
            "cDAQ1Mod1/ai0", min_val=-100, max_val=100, units=ForceUnits.NEWTONS,
            first_electrical_val=0.0, second_electrical_val=2.0,
            electrical_units=BridgeElectricalUnits.MILLIVOLTS_PER_VOLT,
            first_physical_val=10.0, second_physical_val=50.0,
            physical_units=BridgePhysicalUnits.NEWTONS)
        b.ai_channels.add_ai_bridge_chan("cDAQ1Mod1/ai1", units=BridgeUnits.VOLTS_PER_VOLT)
        a.ai_channels.add_ai_accel_chan("cDAQ1Mod3/ai0", units=AccelUnits.METERS_PER_SECOND_SQUARED,
                                        sensitivity=100.0, current_excit_val=0.002)
        for t in (f, a, b):
            t.timing.cfg_samp_clk_timing(51_200.0 if t is a else 2000.0,
                                         sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
        assert f.read(3) == pytest.approx([30.0] * 3)  # 1 mV/V on (0->10 N, 2->50 N)
        assert b.read(2) == pytest.approx([0.5e-3] * 2)  # 0.5 mV/V, in V/V
        acc = np.asarray(a.read(512))  # 100 Hz over exactly one period at 51.2 kS/s
        assert np.sqrt(np.mean(acc**2)) == pytest.approx(2.0 * G / np.sqrt(2), rel=1e-9)


def test_virtual_time_advances_exactly_n_over_rate(clock, channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
        t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
        t.start()
        reader = AnalogMultiChannelReader(t.in_stream)
        reader.verify_array_shape = False
        data = np.zeros((1, 250))
        for k in range(1, 5):
            reader.read_many_sample(data, 250)
            assert clock.now() == pytest.approx(0.25 * k, abs=1e-12)


def read_error(t, n=10, timeout=1.0):
    with pytest.raises(nidaqmx.errors.DaqError) as err:
        t.read(n, timeout=timeout)
    return err.value


@pytest.fixture
def running(channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
        t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
        t.start()
        yield t


def test_injected_overflow_is_a_read_error_200279(server, running):
    server.overflow_next_read()
    err = read_error(running)
    assert isinstance(err, nidaqmx.errors.DaqReadError)
    assert err.error_code == -200279
    assert running.read(2) == pytest.approx([2.0, 2.0])  # one-shot: the next read works


def test_injected_timeout_carries_the_partial_count(server, running):
    server.timeout_next_read(partial=7)
    err = read_error(running)
    assert isinstance(err, nidaqmx.errors.DaqReadError)
    assert (err.error_code, err.samps_per_chan_read) == (-200284, 7)


def test_array_too_small_is_200229(running):
    reader = AnalogMultiChannelReader(running.in_stream)
    reader.verify_array_shape = False
    with pytest.raises(nidaqmx.errors.DaqReadError) as err:
        reader.read_many_sample(np.zeros((1, 5)), 10)
    assert err.value.error_code == -200229


def test_unknown_physical_channel_is_200170(channel):
    with task(channel) as t, pytest.raises(nidaqmx.errors.DaqError) as err:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod7/ai0")
    assert err.value.error_code == -200170
    assert "cDAQ1Mod7/ai0" in str(err.value)


def test_modules_of_different_timebases_cannot_share_a_task(channel):
    with task(channel) as t:
        t.ai_channels.add_ai_bridge_chan("cDAQ1Mod1/ai0")
        with pytest.raises(nidaqmx.errors.DaqError) as err:
            t.ai_channels.add_ai_accel_chan("cDAQ1Mod3/ai0", current_excit_val=0.002)
    assert err.value.error_code == -201399


def test_wrong_measurement_for_the_module_is_refused(channel):
    with task(channel) as t, pytest.raises(nidaqmx.errors.DaqError) as err:
        t.ai_channels.add_ai_accel_chan("cDAQ1Mod2/ai0", current_excit_val=0.002)
    assert err.value.error_code == -200431


def test_iepe_current_other_than_2_ma_is_refused(channel):
    with task(channel) as t, pytest.raises(nidaqmx.errors.DaqError) as err:
        t.ai_channels.add_ai_accel_chan("cDAQ1Mod3/ai0")  # nidaqmx defaults to 4 mA
    assert err.value.error_code == -200077


def test_a_task_left_unread_overflows_while_another_paces(channel):
    with task(channel, "a") as a, task(channel, "b") as b:
        for t in (a, b):
            t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0" if t is a else "cDAQ1Mod2/ai1")
            t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
        reader = AnalogMultiChannelReader(a.in_stream)
        reader.read_many_sample(np.zeros((1, 10_000)), 10_000)  # b's buffer is now full
        assert len(b.read(10)) == 10
        reader.read_many_sample(np.zeros((1, 11)), 11)  # b is now 10,001 samples behind
        assert read_error(b).error_code == -200279


def test_realtime_read_times_out_with_what_the_wall_clock_produced(channel):
    # Real-time mode: 5 s pass (skipped, not waited), then a read of 100 s with a zero
    # timeout returns at once with what the sample clock took meanwhile.
    rt = VirtualClock(realtime=True)
    with DaqGrpcServer(rt) as srv:
        ch = grpc.insecure_channel(srv.address)
        with task(ch) as t:
            t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
            t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
            rt.skip(5.0)
            wall = time.monotonic()
            err = read_error(t, n=100_000, timeout=0.0)
            assert time.monotonic() - wall < 1.0  # no wait on the wall clock
            assert err.error_code == -200284
            # 5 s at 1 kS/s, plus the few milliseconds the test itself took.
            assert 5000 <= err.samps_per_chan_read < 6000
        ch.close()


def test_realtime_reader_that_falls_behind_overflows(channel):
    rt = VirtualClock(realtime=True)
    with DaqGrpcServer(rt) as srv:
        ch = grpc.insecure_channel(srv.address)
        with task(ch) as t:
            t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
            t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
            rt.skip(11.0)  # 11 s pass unread: more than the 10 kS buffer
            assert read_error(t).error_code == -200279
        ch.close()


def test_dropped_server_is_an_rpc_error(server, channel):
    t = task(channel)
    t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
    server.drop()
    with pytest.raises(nidaqmx.errors.RpcError) as err:
        t.timing.cfg_samp_clk_timing(1000.0)
    assert err.value.rpc_code == grpc.StatusCode.UNAVAILABLE
    with pytest.raises(nidaqmx.errors.RpcError):
        t.close()


def test_finite_task_reads_beyond_its_end_time_out_with_what_was_left(channel):
    with task(channel) as t:
        t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
        t.timing.cfg_samp_clk_timing(1000.0, samps_per_chan=20)  # nidaqmx default: finite
        t.start()
        assert len(t.read(15)) == 15
        err = read_error(t, n=10)
        assert (err.error_code, err.samps_per_chan_read) == (-200284, 5)


def test_realtime_samples_already_taken_are_read_without_waiting(channel):
    rt = VirtualClock(realtime=True)
    with DaqGrpcServer(rt) as srv:
        ch = grpc.insecure_channel(srv.address)
        with task(ch) as t:
            t.ai_channels.add_ai_voltage_chan("cDAQ1Mod2/ai0")
            t.timing.cfg_samp_clk_timing(1000.0, sample_mode=AcquisitionType.CONTINUOUS)
            t.start()
            rt.skip(2.0)
            wall = time.monotonic()
            assert len(t.read(1500, timeout=0.0)) == 1500
            assert time.monotonic() - wall < 1.0
        ch.close()


@pytest.mark.parametrize("realtime", [False, True])
def test_clock_skip_jumps_ahead_in_both_modes_and_never_back(realtime):
    c = VirtualClock(realtime=realtime, start=3.0)
    before = c.now()
    after = c.skip(7.5)
    assert 7.5 <= after - before < 8.0
    assert c.now() >= after
    with pytest.raises(ValueError):
        c.skip(-1.0)
    if not realtime:
        assert after == 10.5 and c.advance(0.5) == 11.0
