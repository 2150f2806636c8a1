"""The Siglent SDG driver: config validation, byte transcripts against the simulated SDG,
and its faults (refusals, a lost link, slow and garbled replies)."""

from __future__ import annotations

import logging
import math

import pytest

from drivers.roles import VibrationSource, missing
from drivers.sdg import SdgConfig, SiglentSdg
from drivers.sdg.driver import agrees
from rig.errors import (
    ConfigError,
    GeneratorRefused,
    InstrumentError,
    LinkDown,
)
from simulators.sdg import SdgServer


@pytest.fixture()
def server():
    with SdgServer() as srv:
        yield srv


def make(server: SdgServer, **changes) -> SiglentSdg:
    return SiglentSdg(SdgConfig(resource=server.resource, timeout=0.3, **changes))


@pytest.fixture()
def gen(server):
    driver = make(server)
    yield driver
    driver.close()


def bswv(n: int, *, freq="400", vpp="0.1", phase="0") -> bytes:
    amp = float(vpp)
    return (f"C{n}:BSWV WVTP,SQUARE,FRQ,{freq}HZ,PERI,{1 / float(freq):g}S,AMP,{vpp}V,"
            f"AMPVRMS,{amp / 2:g}Vrms,OFST,0V,HLEV,{amp / 2:g}V,LLEV,{-amp / 2:g}V,"
            f"PHSE,{phase},DUTY,50\n").encode()


def outp(n: int, state="OFF", plrt="NOR") -> bytes:
    return f"C{n}:OUTP {state},LOAD,HZ,PLRT,{plrt}\n".encode()


NO_ERROR = [("rx", b"SYST:ERR?\n"), ("tx", b"+0, No error\n")]


def readback(**kw) -> list[tuple[str, bytes]]:
    """The read-back of both channels and the phase mode, as the SDG answers it."""
    state = kw.pop("state", "OFF")
    return [("rx", b"C1:OUTP?\n"), ("tx", outp(1, state)), ("rx", b"C1:BSWV?\n"),
            ("tx", bswv(1, **kw)), ("rx", b"C2:OUTP?\n"), ("tx", outp(2, state)),
            ("rx", b"C2:BSWV?\n"), ("tx", bswv(2, phase="180", **kw)),
            ("rx", b"MODE?\n"), ("tx", b"MODE PHASE-LOCKED\n")]


# ---- config ------------------------------------------------------------------------------
def test_config_defaults_and_the_high_impedance_load():
    cfg = SdgConfig.from_dict({"resource": "TCPIP::10.0.0.6::5025::SOCKET", "output_load": "HZ"})
    assert (cfg.frequency, cfg.antiphase, cfg.channels) == (400.0, "phase", (1, 2))
    assert math.isinf(cfg.output_load) and cfg.max_drive_vpp == 10.0
    assert SdgConfig.from_dict({"resource": "A::B", "output_load": "50 ohm",
                                "max_drive_vpp": 10}).output_load == 50.0


@pytest.mark.parametrize(("data", "key"), [
    ({"frequency": "fast"}, "frequency"), ({"frequency": "30 MHz"}, "frequency"),
    ({"antiphase": "mirror"}, "antiphase"), ({"channels": [1, 3]}, "channels"),
    ({"output_load": "20 ohm"}, "output_load"), ({"output_load": "75.5 ohm"}, "output_load"),
    ({"max_drive_vpp": 21.0}, "max_drive_vpp"),
    ({"output_load": "50 ohm", "max_drive_vpp": 12.0}, "max_drive_vpp"),
    ({"amplitude_vpp": 11.0}, "amplitude_vpp"), ({"voltage_limit_high": 5.0}, "voltage_limit_high"),
    ({"timeout": True}, "timeout"), ({"resource": 5}, "resource"),
])
def test_config_errors_name_the_key_and_the_value(data, key):
    with pytest.raises(ConfigError) as info:
        SdgConfig.from_dict({"resource": "TCPIP::h::5025::SOCKET", **data}, "rig.yaml")
    text = str(info.value)
    assert text.startswith("rig.yaml: ") and key in text


def test_a_config_without_resource_is_refused():
    with pytest.raises(ConfigError, match=r"rig\.yaml: .*'resource' is missing"):
        SdgConfig.from_dict({}, "rig.yaml")


def test_the_driver_plays_the_vibration_source_role(gen):
    assert isinstance(gen, VibrationSource) and missing(gen, VibrationSource) == []


# ---- byte transcripts against the simulated SDG --------------------------------------
def test_configure_transcript(server, gen):
    gen.configure()
    sent = [b"*RST", b"*CLS", b"MODE PHASELOCKED",
            b"C1:OUTP OFF,LOAD,HZ,PLRT,NOR",
            b"C1:BSWV WVTP,SQUARE,FRQ,400,AMP,0.1,OFST,0,DUTY,50,PHSE,0",
            b"C2:OUTP OFF,LOAD,HZ,PLRT,NOR",
            b"C2:BSWV WVTP,SQUARE,FRQ,400,AMP,0.1,OFST,0,DUTY,50,PHSE,180"]
    assert server.traffic() == [("rx", c + b"\n") for c in sent] + NO_ERROR + readback()


def test_set_drive_transcript(server, gen):
    gen.configure()
    server.clear_traffic()
    settings = gen.set_drive(2.5, 410.0)
    assert server.traffic() == [("rx", b"C1:BSWV FRQ,410,AMP,2.5\n"),
                                ("rx", b"C2:BSWV FRQ,410,AMP,2.5\n"), *NO_ERROR,
                                *readback(freq="410", vpp="2.5")]
    assert (settings.amplitude_vpp, settings.frequency) == (2.5, 410.0)


def test_an_amplitude_only_change_sends_no_frequency(server, gen):
    gen.configure()
    server.clear_traffic()
    gen.set_drive(1.0)
    sent = [b for d, b in server.traffic() if d == "rx"][:3]
    assert sent == [b"C1:BSWV AMP,1\n", b"C2:BSWV AMP,1\n", b"SYST:ERR?\n"]


def test_output_transcript(server, gen):
    gen.configure()
    server.clear_traffic()
    assert gen.output(True).output_on
    assert server.traffic() == [("rx", b"C1:OUTP ON\n"), ("rx", b"C2:OUTP ON\n"), *NO_ERROR,
                                *readback(state="ON")]


def test_safe_state_transcript(server, gen):
    gen.configure()
    gen.output(True)
    server.clear_traffic()
    report = gen.safe_state()
    assert report.confirmed and report.instrument == "generator"
    assert report.detail == "outputs off (read back)"
    assert server.traffic() == [("rx", b"C1:OUTP OFF\n"), ("rx", b"C2:OUTP OFF\n"),
                                ("rx", b"C1:OUTP?\n"), ("tx", outp(1)),
                                ("rx", b"C2:OUTP?\n"), ("tx", outp(2)), *NO_ERROR]


def test_outputs_asks_the_state_and_amplitude_of_each_channel(server, gen):
    gen.configure()
    gen.set_drive(2.5)
    gen.output(True)
    server.clear_traffic()
    assert gen.outputs() == ((True, 2.5), (True, 2.5))
    rx = [m for d, m in server.traffic() if d == "rx"]
    assert rx == [b"C1:OUTP?\n", b"C1:BSWV?\n", b"C2:OUTP?\n", b"C2:BSWV?\n"]
    gen.safe_state()
    assert gen.outputs() == ((False, 2.5), (False, 2.5))


# ---- against the simulated SDG --------------------------------------------------------
def test_identity(gen):
    ident = gen.identity()
    assert (ident.vendor, ident.model, ident.serial) == (
        "Siglent Technologies", "SDG2042X", "SDG2XSIM000001")


def test_configure_puts_channel_two_in_antiphase_by_phase(server, gen):
    settings = gen.configure()
    one, two = server.channel_state(1), server.channel_state(2)
    assert (one.function, one.frequency, one.duty_cycle, one.offset) == ("SQUARE", 400.0, 50.0,
                                                                          0.0)
    assert (two.phase_deg, two.inverted, one.phase_deg) == (180.0, False, 0.0)
    assert server.snapshot().mode == "PHASE-LOCKED"
    assert not one.output_on and not two.output_on and math.isinf(one.load)
    assert [c.limit_on for c in settings.channels] == [False, False]
    assert settings.channels[0].limit_high == 10.0  # the SDG's own range, open circuit


def test_configure_by_polarity_inverts_channel_two(server):
    gen = make(server, antiphase="polarity")
    settings = gen.configure()
    assert server.channel_state(2).inverted and server.channel_state(2).phase_deg == 0.0
    assert not server.channel_state(1).inverted
    assert settings.channels[1].polarity_inverted


def test_a_numeric_load_is_sent_in_whole_ohms(server):
    gen = make(server, output_load=50, max_drive_vpp=10.0, amplitude_vpp=2.0)
    gen.configure()
    assert b"C1:OUTP OFF,LOAD,50,PLRT,NOR\n" in [m for d, m in server.traffic() if d == "rx"]
    assert server.channel_state(1).load == 50.0
    assert server.channel_state(1).amplitude_vpp == pytest.approx(2.0)


def test_a_single_channel_is_not_phase_locked(server):
    gen = make(server, channels=[1])
    gen.configure()
    rx = [m for d, m in server.traffic() if d == "rx"]
    assert b"MODE PHASELOCKED\n" not in rx and b"MODE?\n" not in rx and b"C2:OUTP?\n" not in rx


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


def test_a_drive_above_the_config_maximum_sends_nothing(server, gen):
    gen.configure()
    server.clear_traffic()
    with pytest.raises(ConfigError, match="max_drive_vpp"):
        gen.set_drive(10.5)
    with pytest.raises(ConfigError, match="25 MHz"):
        gen.set_drive(1.0, frequency=3e7)
    assert server.traffic() == []


def test_a_value_the_sdg_clamps_silently_is_a_refusal(server, gen):
    """Someone at the front panel set a 50 ohm load: the SDG takes it without an error
    (and halves what it shows); the read-back of the next change names it."""
    gen.configure()
    server.instrument.execute("C1:OUTP LOAD,50")
    with pytest.raises(GeneratorRefused) as info:
        gen.set_drive(9.0)
    assert info.value.code is None and "clamps" in str(info.value)
    assert "channel 1 load sent inf, reads 50.0" in str(info.value)
    assert "channel 1 amplitude_vpp sent 9.0" not in str(info.value)  # 9 V fits 10 V at 50


def test_the_amplitude_clamped_to_the_instrument_range_is_caught(server):
    gen = make(server, max_drive_vpp=20.0)
    gen.configure()
    server.instrument.execute("C1:BSWV OFST,5")  # 5 V offset leaves room for 10 Vpp
    with pytest.raises(GeneratorRefused, match=r"channel 1 amplitude_vpp sent 12\.0, reads 10\.0"):
        gen.set_drive(12.0)


def test_channels_no_longer_phase_locked_are_a_refusal(server, gen):
    gen.configure()
    server.instrument.execute("MODE INDEPENDENT")
    with pytest.raises(GeneratorRefused, match="not phase-locked"):
        gen.set_drive(1.0)


def test_a_queued_error_is_reported_with_its_code_and_drained(server, gen):
    gen.configure()
    server.instrument.execute("C1:BOGUS 1")  # -113, as an SDG's parser would queue it
    with pytest.raises(GeneratorRefused, match="-113") as info:
        gen.set_drive(1.0)
    assert info.value.code == -113 and len(info.value.errors) == 1
    assert gen.set_drive(1.0).amplitude_vpp == 1.0  # the queue was drained


def test_a_read_back_within_the_echo_resolution_confirms_the_value_sent(server, gen):
    gen.configure()
    settings = gen.set_drive(3.14159265)  # the SDG echoes 3.14159V
    assert settings.amplitude_vpp == 3.14159265
    assert server.channel_state(1).amplitude_vpp == 3.14159265
    assert agrees("amplitude_vpp", 3.14159265, 3.14159)
    assert not agrees("amplitude_vpp", 3.1416, 3.14159)
    assert agrees("amplitude_vpp", 9.999996, 10.0)  # %g rounded into the next decade
    assert agrees("frequency", 400.00000001, 400.0) and not agrees("frequency", 400.001, 400.0)


def test_reconnects_once_after_a_dropped_link(server, gen, caplog):
    gen.configure()
    server.drop_link()
    server.restore_link()
    with caplog.at_level(logging.WARNING):
        assert gen.set_drive(2.0).amplitude_vpp == 2.0
    assert "reconnecting" in caplog.text
    assert server.channel_state(1).amplitude_vpp == 2.0


def test_a_permanent_drop_is_link_down_naming_the_resource(server, gen):
    gen.configure()
    server.drop_link()
    with pytest.raises(LinkDown) as info:
        gen.set_drive(2.0)
    assert server.resource in str(info.value) and "LAN cable" in str(info.value)
    assert "VXI-11" in str(info.value)
    server.restore_link()
    assert gen.set_drive(2.0).amplitude_vpp == 2.0






def test_safe_state_of_a_hung_sdg_is_bounded(server, gen):
    import time

    gen.configure()
    server.delay_replies(5.0)
    t0 = time.monotonic()
    report = gen.safe_state()
    assert not report.confirmed and time.monotonic() - t0 < 1.5  # two 0.3 s tries
    server.delay_replies(0)


def test_the_context_manager_leaves_the_outputs_off(server):
    with make(server) as gen:
        gen.configure()
        gen.output(True)
        assert server.channel_state(1).output_on
    assert not server.channel_state(1).output_on and not server.channel_state(2).output_on
