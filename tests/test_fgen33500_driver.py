"""The 33522B driver: config validation, byte transcripts, and runs against the simulator."""

from __future__ import annotations

import logging
import math

import pytest

from drivers.fgen33500 import (
    Generator33500,
    GeneratorConfig,
    GeneratorRefused,
)
from drivers.roles import VibrationSource
from rig.errors import ConfigError, InstrumentError, InstrumentRefused, LinkDown
from simulators.fgen33500 import Generator33500Server

NR3 = "{:+.14E}".format


@pytest.fixture()
def server():
    with Generator33500Server() as srv:
        yield srv


def make(server: Generator33500Server, **changes) -> Generator33500:
    return Generator33500(GeneratorConfig(resource=server.resource, timeout=0.3, **changes))


@pytest.fixture()
def gen(server):
    driver = make(server)
    yield driver
    driver.close()


def readback_query(n: int) -> bytes:
    return (f"SOUR{n}:FUNC?;SOUR{n}:FREQ?;SOUR{n}:VOLT?;SOUR{n}:VOLT:OFFS?;"
            f"SOUR{n}:FUNC:SQU:DCYC?;SOUR{n}:PHAS?;OUTP{n}:POL?;OUTP{n}?;OUTP{n}:LOAD?;"
            f"SOUR{n}:VOLT:LIM:LOW?;SOUR{n}:VOLT:LIM:HIGH?;SOUR{n}:VOLT:LIM:STAT?;"
            f"SOUR{n}:VOLT:UNIT?\n").encode()


def readback_reply(*, freq=400.0, vpp=0.1, phase=0.0, pol="NORM", out="0") -> bytes:
    return (f"SQU;{NR3(freq)};{NR3(vpp)};+0.00000000000000E+00;+5.00000000000000E+01;"
            f"{NR3(phase)};{pol};{out};+9.90000000000000E+37;-5.00000000000000E+00;"
            "+5.00000000000000E+00;1;VPP\n").encode()


NO_ERROR = [("rx", b"SYST:ERR?\n"), ("tx", b'+0,"No error"\n')]


# ---- config ------------------------------------------------------------------------------
def test_config_from_dict_defaults_and_inf_load():
    cfg = GeneratorConfig.from_dict({"resource": "TCPIP::10.0.0.5::5025::SOCKET",
                                     "output_load": "INF", "channels": [1, 2]})
    assert cfg.frequency == 400.0 and cfg.antiphase == "phase" and cfg.channels == (1, 2)
    assert math.isinf(cfg.output_load)
    cfg = GeneratorConfig.from_dict({"resource": "A::B", "output_load": "50 ohm"})
    assert cfg.output_load == 50


@pytest.mark.parametrize(
    ("data", "key"),
    [({"frequency": "fast"}, "frequency"), ({"frequency": "50 MHz"}, "frequency"),
     ({"antiphase": "mirror"}, "antiphase"), ({"channels": [1, 3]}, "channels"),
     ({"output_load": "open"}, "output_load"), ({"timeout": True}, "timeout"),
     ({"max_drive_vpp": 12.0}, "max_drive_vpp"),
     ({"voltage_limit_low": "6 V"}, "voltage_limit_high"),
     ({"output_load": "50 ohm", "voltage_limit_high": "8 V"}, "voltage_limit_high"),
     ({"amplitude_vpp": 11.0}, "amplitude_vpp"), ({"colour": "red"}, "colour"),
     ({"resource": 5}, "resource")],
)
def test_config_errors_name_source_key_and_value(data, key):
    with pytest.raises(ConfigError) as info:
        GeneratorConfig.from_dict({"resource": "TCPIP::h::5025::SOCKET", **data}, "rig.yaml")
    text = str(info.value)
    assert text.startswith("rig.yaml: ") and key in text


def test_direct_construction_normalises_like_from_dict():
    cfg = GeneratorConfig(resource="A::B", channels=[2], output_load="inf", frequency=400)
    assert cfg.channels == (2,) and math.isinf(cfg.output_load)
    assert isinstance(cfg.frequency, float) and hash(cfg)
    with pytest.raises(ConfigError, match="<config>: generator frequency"):
        GeneratorConfig(resource="A::B", frequency=math.nan)


def test_config_without_resource_is_refused():
    with pytest.raises(ConfigError, match=r"rig\.yaml: .*'resource' is missing"):
        GeneratorConfig.from_dict({}, "rig.yaml")


def test_driver_plays_the_vibration_source_role(gen):
    assert isinstance(gen, VibrationSource)


# ---- byte transcripts --------------------------------------------------------------------
def test_configure_transcript(server, gen):
    gen.configure()
    commands = [b"*RST", b"*CLS"]
    for n, phase in ((1, b"0"), (2, b"180")):
        ch = str(n).encode()
        commands += [b"OUTP" + ch + b" OFF", b"OUTP" + ch + b":LOAD INF",
                     b"SOUR" + ch + b":FUNC SQU", b"SOUR" + ch + b":VOLT:UNIT VPP",
                     b"SOUR" + ch + b":FUNC:SQU:DCYC 50", b"SOUR" + ch + b":VOLT:OFFS 0",
                     b"SOUR" + ch + b":VOLT 0.1", b"SOUR" + ch + b":FREQ 400",
                     b"SOUR" + ch + b":VOLT:LIM:HIGH 5", b"SOUR" + ch + b":VOLT:LIM:LOW -5",
                     b"SOUR" + ch + b":VOLT:LIM:STAT ON", b"OUTP" + ch + b":POL NORM",
                     b"SOUR" + ch + b":PHAS " + phase]
    commands.append(b"PHAS:SYNC")
    assert server.traffic() == [("rx", c + b"\n") for c in commands] + NO_ERROR + [
        ("rx", readback_query(1)), ("tx", readback_reply()),
        ("rx", readback_query(2)), ("tx", readback_reply(phase=180.0))]


def test_set_drive_transcript(server, gen):
    gen.configure()
    server.clear_traffic()
    settings = gen.set_drive(2.5, 410.0)
    assert server.traffic() == [
        ("rx", b"SOUR1:VOLT 2.5\n"), ("rx", b"SOUR1:FREQ 410\n"),
        ("rx", b"SOUR2:VOLT 2.5\n"), ("rx", b"SOUR2:FREQ 410\n"), ("rx", b"PHAS:SYNC\n"),
        *NO_ERROR,
        ("rx", readback_query(1)), ("tx", readback_reply(freq=410.0, vpp=2.5)),
        ("rx", readback_query(2)), ("tx", readback_reply(freq=410.0, vpp=2.5, phase=180.0))]
    assert (settings.amplitude_vpp, settings.frequency) == (2.5, 410.0)


def test_amplitude_only_change_sends_no_frequency_or_sync(server, gen):
    gen.configure()
    server.clear_traffic()
    gen.set_drive(1.0)
    sent = [b for d, b in server.traffic() if d == "rx"][:3]
    assert sent == [b"SOUR1:VOLT 1\n", b"SOUR2:VOLT 1\n", b"SYST:ERR?\n"]


def test_safe_state_transcript(server, gen):
    gen.configure()
    gen.output(True)
    server.clear_traffic()
    assert gen.safe_state().confirmed is True
    assert server.traffic() == [("rx", b"OUTP1 OFF\n"), ("rx", b"OUTP2 OFF\n"),
                                ("rx", b"OUTP1?;OUTP2?\n"), ("tx", b"0;0\n"), *NO_ERROR]


def test_refusal_transcript_drains_every_error(server, gen):
    gen.configure()
    server.instrument.execute("OUTP1:LOAD 10;OUTP2:LOAD 10")  # someone at the front panel
    server.clear_traffic()
    with pytest.raises(GeneratorRefused) as info:
        gen.set_drive(4.0)
    replies = [b for d, b in server.traffic() if d == "tx"]
    assert replies[:3] == [b'-222,"Data out of range;value clipped to upper limit"\n',
                           b'-221,"Settings conflict;amplitude limited by VOLT:LIM"\n',
                           b'-222,"Data out of range;value clipped to upper limit"\n']
    assert info.value.code == -222 and len(info.value.errors) == 4


# ---- against the simulator ---------------------------------------------------------------
def test_identity(gen):
    ident = gen.identity()
    assert (ident.vendor, ident.model, ident.serial) == (
        "Agilent Technologies", "33522B", "MY00000001")


def test_configure_puts_channel_two_in_antiphase_by_phase(server, gen):
    settings = gen.configure()
    one, two = server.channel_state(1), server.channel_state(2)
    assert (one.function, one.frequency, one.duty_cycle, one.offset) == ("SQU", 400.0, 50.0, 0.0)
    assert (two.phase_deg, two.inverted, one.phase_deg) == (180.0, False, 0.0)
    assert server.snapshot().phases_synced
    assert not one.output_on and not two.output_on
    assert [c.limit_on for c in settings.channels] == [True, True]


def test_configure_by_polarity_inverts_channel_two(server):
    gen = make(server, antiphase="polarity")
    gen.configure()
    assert server.channel_state(2).inverted and server.channel_state(2).phase_deg == 0.0
    assert not server.channel_state(1).inverted


def test_output_and_safe_state(server, gen):
    gen.configure()
    gen.set_drive(3.0)
    assert gen.output(True).output_on
    assert server.channel_state(1).output_on and server.channel_state(2).output_on
    assert server.channel_state(2).amplitude_vpp == 3.0
    assert gen.safe_state().confirmed
    assert not server.channel_state(1).output_on and not server.channel_state(2).output_on


def test_output_before_configure_is_refused(gen):
    with pytest.raises(InstrumentError, match="configure"):
        gen.output(True)


def test_drive_above_the_config_maximum_sends_nothing(server, gen):
    gen.configure()
    server.clear_traffic()
    with pytest.raises(ConfigError, match="max_drive_vpp"):
        gen.set_drive(10.5)
    with pytest.raises(ConfigError):
        gen.set_drive(1.0, frequency=-4.0)
    assert server.traffic() == []


def test_drive_clipped_by_the_instrument_limits_is_a_refusal(server, gen):
    gen.configure()
    server.instrument.execute("SOUR1:VOLT:LIM:HIGH 0.5;SOUR1:VOLT:LIM:LOW -0.5")
    with pytest.raises(InstrumentRefused) as info:
        gen.set_drive(4.0)
    assert info.value.code == -221 and "-221" in str(info.value)
    assert "VOLT:LIM" in str(info.value)
    assert server.channel_state(1).amplitude_vpp == pytest.approx(1.0)


def test_silent_change_is_caught_by_read_back(server, gen):
    gen.configure()
    server.instrument.execute("OUTP2:POL INV")  # no error queued, but not what we set
    with pytest.raises(GeneratorRefused, match="polarity_inverted") as info:
        gen.set_drive(1.0)
    assert info.value.code is None


def test_stale_errors_surface_at_the_next_batch(server, gen):
    gen.configure()
    server.instrument.execute("BOGUS")
    with pytest.raises(GeneratorRefused, match="-113"):
        gen.set_drive(1.0)
    assert gen.set_drive(1.0).amplitude_vpp == 1.0  # the queue was drained


def test_reconnects_once_after_a_dropped_link(server, gen, caplog):
    gen.configure()
    server.drop_link()
    server.restore_link()
    with caplog.at_level(logging.WARNING):
        assert gen.set_drive(2.0).amplitude_vpp == 2.0
    assert "reconnecting" in caplog.text
    assert server.channel_state(1).amplitude_vpp == 2.0


def test_permanent_drop_raises_link_down_naming_the_resource(server, gen):
    gen.configure()
    server.drop_link()
    with pytest.raises(LinkDown) as info:
        gen.set_drive(2.0)
    assert server.resource in str(info.value) and "LAN cable" in str(info.value)
    server.restore_link()
    assert gen.set_drive(2.0).amplitude_vpp == 2.0


def test_no_instrument_at_all_is_link_down(server):
    gen = make(server)
    server.drop_link()
    with pytest.raises(LinkDown):
        gen.identity()






def test_context_manager_leaves_outputs_off(server):
    with make(server) as gen:
        gen.configure()
        gen.output(True)
        assert server.channel_state(1).output_on
    assert not server.channel_state(1).output_on and not server.channel_state(2).output_on


def test_outputs_is_one_query_of_state_and_amplitude(server, gen):
    gen.configure()
    gen.set_drive(2.5)
    gen.output(True)
    server.clear_traffic()
    assert gen.outputs() == ((True, 2.5), (True, 2.5))
    rx = [m for d, m in server.traffic() if d == "rx"]
    assert rx == [b"OUTP1?;SOUR1:VOLT?;OUTP2?;SOUR2:VOLT?\n"]
    gen.safe_state()
    assert gen.outputs() == ((False, 2.5), (False, 2.5))
