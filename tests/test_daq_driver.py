"""The DAQ driver (drivers.daq) against the simulated device server: calibrations,
pacing, tare and the rig's typed errors."""

from __future__ import annotations

import time

import numpy as np
import pytest

from drivers.daq import DaqConfig, LidCurve, NiDaq
from rig.errors import (
    ConfigError,
    DaqBufferOverflow,
    DaqChannelError,
    DaqError,
    DaqTimeout,
    LinkDown,
)
from simulators.clock import VirtualClock
from simulators.daq import DaqGrpcServer, DefaultSource, Sine

G = 9.80665
LID = {"physical_channel": "cDAQ1Mod2/ai0", "rate_hz": 2000.0,
       "volts": [0.0, 1.0, 3.0, 10.0], "metres": [0.010, 0.030, 0.040, 0.045]}


def config(address: str | None, **over) -> DaqConfig:
    data = {
        "grpc_address": address,
        "force": {"physical_channel": "cDAQ1Mod1/ai0", "rate_hz": 2000.0,
                  "electrical_mv_per_v": [0.0, 2.0], "newtons": [0.0, 100.0]},
        "lid": dict(LID),
        "accel": {"physical_channel": "cDAQ1Mod3/ai0", "rate_hz": 2048.0,
                  "sensitivity_mv_per_g": 100.0},
    }
    data.update(over)
    return DaqConfig.from_dict({k: v for k, v in data.items() if v is not None or
                                k == "grpc_address"}, source="rig.yaml")


@pytest.fixture
def clock() -> VirtualClock:
    return VirtualClock()


@pytest.fixture
def server(clock):
    source = DefaultSource(per_channel={
        "cDAQ1Mod1/ai0": Sine(0.8, 0.2, 4.0),  # mV/V: 40 N +/- 10 N at 4 Hz
        "cDAQ1Mod2/ai0": Sine(2.0, 0.0),  # V: lid at 35 mm
        "cDAQ1Mod3/ai0": Sine(0.0, 1.5, 64.0),  # g
    })
    with DaqGrpcServer(clock, source) as srv:
        yield srv


@pytest.fixture
def daq(server):
    with NiDaq(config(server.address)) as d:
        d.start()
        yield d


def test_start_reports_the_actual_rates(server):
    with NiDaq(config(server.address)) as d:
        rates = d.start({"force": 1000.0})
        assert rates == {"force": pytest.approx(50_000 / 31), "lid": 2000.0, "accel": 2048.0}
        assert d.actual_rate == pytest.approx(50_000 / 31)


def test_block_is_calibrated_in_si(daq, clock):
    block = daq.read_block(500)  # 0.25 s = one period of the 4 Hz force
    assert block.start_s == 0.0 and block.duration_s == pytest.approx(0.25)
    assert clock.now() == pytest.approx(0.25)
    assert np.mean(block.force) == pytest.approx(40.0, abs=1e-9)
    assert block.force.max() == pytest.approx(50.0, abs=1e-3)
    np.testing.assert_allclose(block.lid, 0.035)  # 2 V between (1 V, 30 mm) and (3 V, 40 mm)
    assert block.accel.values.size == 512  # the same 0.25 s at 2048 S/s
    assert block.accel.rms_g == pytest.approx(1.5 / np.sqrt(2), rel=1e-9)
    assert block.accel.rms == pytest.approx(1.5 * G / np.sqrt(2), rel=1e-9)
    np.testing.assert_allclose(block.accel.g * G, block.accel.values)


def test_tare_zeroes_the_force(daq):
    assert daq.tare(500) == pytest.approx(40.0, abs=1e-9)
    block = daq.read_block(500)
    assert np.mean(block.force) == pytest.approx(0.0, abs=1e-9)
    assert block.force.max() == pytest.approx(10.0, abs=1e-3)


def test_force_on_a_voltage_channel_uses_gain_and_offset(clock):
    source = DefaultSource(per_channel={"cDAQ1Mod2/ai1": Sine(1.5, 0.0)})
    with DaqGrpcServer(clock, source) as srv:
        force = {"physical_channel": "cDAQ1Mod2/ai1", "rate_hz": 2000.0, "mode": "voltage",
                 "newtons_per_volt": 20.0, "offset_n": -5.0}
        with NiDaq(config(srv.address, force=force, accel=None)) as d:
            d.start()
            block = d.read_block(10)
            np.testing.assert_allclose(block.force, 25.0)
            assert d.tare(10) == pytest.approx(25.0)
            np.testing.assert_allclose(d.read_block(10).force, 0.0, atol=1e-12)


def test_lid_outside_its_table_is_an_error(clock):
    source = DefaultSource(per_channel={"cDAQ1Mod2/ai0": Sine(-0.5, 0.0)})
    with DaqGrpcServer(clock, source) as srv, NiDaq(config(srv.address)) as d:
        d.start()
        with pytest.raises(DaqError, match="outside its calibration table"):
            d.read_block(10)


def test_lid_curve_is_non_linear_and_exact_at_its_points():
    curve = LidCurve.from_points(LID["volts"], LID["metres"])
    np.testing.assert_allclose(curve.height(np.array(LID["volts"])), LID["metres"])
    assert curve.height(np.array([0.5, 2.0, 6.5])) == pytest.approx([0.020, 0.035, 0.0425])
    with pytest.raises(ConfigError, match="increase strictly"):
        LidCurve.from_points([0.0, 2.0, 1.0], [0.0, 0.1, 0.2])
    with pytest.raises(ConfigError, match="strictly monotone"):
        LidCurve.from_points([0.0, 1.0, 2.0], [0.0, 0.1, 0.05])


def test_virtual_hour_at_1ks_in_blocks_is_fast(clock):
    with DaqGrpcServer(clock) as srv:
        cfg = config(srv.address, force=None, accel=None,
                     lid={**LID, "rate_hz": 1000.0, "volts": [-10.0, 10.0],
                          "metres": [0.0, 0.1]})
        with NiDaq(cfg) as d:
            d.start()
            wall = time.perf_counter()
            total = 0
            for _ in range(360):
                total += d.read_block(10_000).lid.size
            assert time.perf_counter() - wall < 10.0
    assert total == 3_600_000
    assert clock.now() == pytest.approx(3600.0, abs=1e-9)


def test_modules_at_different_rates_stay_aligned_over_many_blocks(daq, clock):
    counts = {"force": 0, "lid": 0, "accel": 0}
    for _ in range(7):
        b = daq.read_block(333)
        counts["force"] += b.force.size
        counts["lid"] += b.lid.size
        counts["accel"] += b.accel.values.size
    seconds = 7 * 333 / 2000.0
    assert counts == {"force": 2331, "lid": 2331, "accel": int(seconds * 2048)}
    assert clock.now() == pytest.approx(seconds, abs=1e-3)


def test_overflow_is_a_typed_error(server, daq):
    server.overflow_next_read()
    with pytest.raises(DaqBufferOverflow, match="did not read fast enough: raise the block"):
        daq.read_block(10)


def test_timeout_is_a_typed_error_with_the_partial_count(server, daq):
    server.timeout_next_read(partial=3)
    with pytest.raises(DaqTimeout, match="with 3 samples") as err:
        daq.read_block(10)
    assert err.value.samples_read == 3


def test_unknown_channel_is_named(server):
    cfg = config(server.address, lid={**LID, "physical_channel": "cDAQ1Mod7/ai0"})
    d = NiDaq(cfg)
    with pytest.raises(DaqChannelError, match="cDAQ1Mod7/ai0"):
        d.start()
    assert d.actual_rates == {}  # start failed cleanly: nothing left open


def test_unreachable_server_is_link_down():
    with DaqGrpcServer(VirtualClock()) as srv:
        address = srv.address
    with pytest.raises(LinkDown, match=address):
        NiDaq(config(address)).start()


def test_server_lost_mid_run_is_link_down_and_safe_state_does_not_raise(server, daq):
    server.drop()
    with pytest.raises(LinkDown):
        daq.read_block(10)
    daq.safe_state()


def test_sensors_on_one_module_share_a_task_and_rate(clock):
    source = DefaultSource(per_channel={"cDAQ1Mod2/ai1": Sine(1.0, 0.0)})
    with DaqGrpcServer(clock, source) as srv:
        force = {"physical_channel": "cDAQ1Mod2/ai1", "rate_hz": 2000.0, "mode": "voltage",
                 "newtons_per_volt": 2.0}
        with NiDaq(config(srv.address, force=force, accel=None)) as d:
            d.start()
            assert srv.calls.count("CreateTask") == 1
            np.testing.assert_allclose(d.read_block(4).force, 2.0)
        with NiDaq(config(srv.address, force={**force, "rate_hz": 1000.0}, accel=None)) as d, \
                pytest.raises(ConfigError, match="share module cDAQ1Mod2"):
            d.start()


@pytest.mark.parametrize(("section", "key", "value", "why"), [
    ("force", "rate_hz", -5, "must be positive"),
    ("force", "mode", "optical", "must be 'bridge' or 'voltage'"),
    ("force", "electrical_mv_per_v", [1.0, 1.0], "must differ"),
    ("force", "excitation_v", 12.0, "2..10 V"),
    ("accel", "iepe_current_a", 0.004, "0.002 A"),
    ("accel", "sensitivity_mv_per_g", "100", "finite number"),
    ("lid", "physical_channel", "ai0", "cDAQ1Mod1/ai0"),
])
def test_config_errors_name_source_key_and_value(section, key, value, why):
    data = {"grpc_address": "127.0.0.1:1",
            "force": {"physical_channel": "cDAQ1Mod1/ai0", "rate_hz": 2000.0,
                      "electrical_mv_per_v": [0.0, 2.0], "newtons": [0.0, 100.0]},
            "lid": dict(LID),
            "accel": {"physical_channel": "cDAQ1Mod3/ai0", "rate_hz": 2048.0,
                      "sensitivity_mv_per_g": 100.0}}
    data[section][key] = value
    with pytest.raises(ConfigError) as err:
        DaqConfig.from_dict(data, source="rig.yaml")
    message = str(err.value)
    assert message.startswith(f"rig.yaml: {section}.{key} = {value!r}")
    assert why in message


def test_config_needs_a_sensor_and_a_valid_address():
    with pytest.raises(ConfigError, match="at least one of"):
        DaqConfig.from_dict({"grpc_address": None}, source="rig.yaml")
    with pytest.raises(ConfigError, match="grpc_address = 'nowhere'"):
        DaqConfig.from_dict({"grpc_address": "nowhere", "lid": LID}, source="rig.yaml")
    with pytest.raises(ConfigError, match=r"lid\.metres is missing"):
        DaqConfig.from_dict({"grpc_address": None,
                             "lid": {k: v for k, v in LID.items() if k != "metres"}})
