"""The simulated Siglent SDG driven by raw pyvisa, as a vendor-style client would use it:
its replies, its silent clamps, its error queue (the shared SCPI core's), its faults."""

from __future__ import annotations

import math
import socket

import pytest
import pyvisa

from simulators.scpi.device import QUEUE_SIZE
from simulators.sdg import SdgModel, SdgServer


@pytest.fixture()
def server():
    with SdgServer() as srv:
        yield srv


@pytest.fixture()
def inst(server):
    rm = pyvisa.ResourceManager("@py")
    res = rm.open_resource(server.resource, read_termination="\n", write_termination="\n",
                           timeout=1000)
    yield res
    res.close()
    rm.close()


def fields(reply: str) -> dict[str, str]:
    _, body = reply.split(" ", 1)
    tokens = body.split(",")
    return dict(zip(tokens[::2], tokens[1::2], strict=True))


def test_identity_and_the_power_on_state(inst):
    vendor, model, serial, firmware = inst.query("*IDN?").split(",")
    assert (vendor, model) == ("Siglent Technologies", "SDG2042X") and serial and firmware
    assert inst.query("C1:BSWV?") == ("C1:BSWV WVTP,SINE,FRQ,1000HZ,PERI,0.001S,AMP,4V,"
                                      "AMPVRMS,1.414Vrms,OFST,0V,HLEV,2V,LLEV,-2V,PHSE,0")
    assert inst.query("C2:OUTP?") == "C2:OUTP OFF,LOAD,HZ,PLRT,NOR"
    assert inst.query("MODE?") == "MODE PHASE-LOCKED"
    assert inst.query("SYST:ERR?") == "+0, No error"
    assert inst.query("*OPC?") == "1"


def test_a_square_wave_in_one_command_reads_back_with_its_units(inst):
    inst.write("C1:BSWV WVTP,SQUARE,FRQ,400,AMP,5,OFST,0,DUTY,50")
    assert inst.query("C1:BSWV?") == ("C1:BSWV WVTP,SQUARE,FRQ,400HZ,PERI,0.0025S,AMP,5V,"
                                      "AMPVRMS,2.5Vrms,OFST,0V,HLEV,2.5V,LLEV,-2.5V,PHSE,0,"
                                      "DUTY,50")
    inst.write("C1:OUTP ON,LOAD,HZ")
    assert inst.query("C1:OUTP?") == "C1:OUTP ON,LOAD,HZ,PLRT,NOR"
    assert inst.query("SYST:ERR?") == "+0, No error"


def test_numbers_echo_six_digits_and_the_frequency_ten(server, inst):
    inst.write("C1:BSWV FRQ,12345678.123456,AMP,1.23456789")
    f = fields(inst.query("C1:BSWV?"))
    assert (f["FRQ"], f["AMP"]) == ("12345678.12HZ", "1.23457V")
    assert server.channel_state(1).amplitude_vpp == 1.23456789  # held, not as echoed


@pytest.mark.parametrize(("command", "key", "expected"), [
    ("C1:BSWV WVTP,SQUARE,FRQ,50E6", "FRQ", "25000000HZ"),  # the square's top
    ("C1:BSWV FRQ,50E6", "FRQ", "40000000HZ"),  # the sine's top
    ("C1:BSWV AMP,0.0001", "AMP", "0.002V"),
    ("C1:BSWV AMP,25", "AMP", "20V"),
    ("C1:BSWV OFST,12", "OFST", "8V"),  # +-(10 V - 4 Vpp / 2)
    ("C1:BSWV PHSE,725", "PHSE", "5"),
    ("C1:BSWV PHSE,-400", "PHSE", "-40"),
    ("C1:BSWV PHSE,360", "PHSE", "360"),
])
def test_out_of_range_values_are_clamped_without_an_error(inst, command, key, expected):
    inst.write(command)
    assert fields(inst.query("C1:BSWV?"))[key] == expected
    assert inst.query("SYST:ERR?") == "+0, No error"


def test_the_square_duty_is_clamped_by_its_shortest_edge(inst):
    inst.write("C1:BSWV WVTP,SQUARE,FRQ,25000000,DUTY,10")
    assert fields(inst.query("C1:BSWV?"))["DUTY"] == "40.75"
    inst.write("C1:BSWV WVTP,SINE,DUTY,30")  # a sine has no duty: ignored, no error
    assert "DUTY" not in fields(inst.query("C1:BSWV?"))
    assert inst.query("SYST:ERR?") == "+0, No error"


def test_a_load_rescales_the_levels_shown_and_is_clamped_to_whole_ohms(server, inst):
    inst.write("C1:BSWV AMP,8")
    inst.write("C1:OUTP LOAD,50")
    f = fields(inst.query("C1:BSWV?"))
    assert (f["AMP"], f["AMPDBM"].endswith("dBm")) == ("4V", True)
    assert inst.query("C1:OUTP?") == "C1:OUTP OFF,LOAD,50,PLRT,NOR"
    assert server.channel_state(1).amplitude_vpp == 4.0 and server.channel_state(1).load == 50
    inst.write("C1:OUTP LOAD,20")
    assert inst.query("C1:OUTP?") == "C1:OUTP OFF,LOAD,50,PLRT,NOR"
    inst.write("C1:OUTP LOAD,1234.5")
    assert inst.query("C1:OUTP?") == "C1:OUTP OFF,LOAD,1234,PLRT,NOR"
    inst.write("C1:OUTP LOAD,HZ")
    assert fields(inst.query("C1:BSWV?"))["AMP"] == "8V" and math.isinf(
        server.channel_state(1).load)


def sync(inst) -> None:
    """Writes get no reply: a query makes sure the server has run them."""
    assert inst.query("*OPC?") == "1"


def test_polarity_and_the_phase_mode(server, inst):
    inst.write("C2:OUTP PLRT,INVT")
    sync(inst)
    assert server.channel_state(2).inverted and not server.channel_state(1).inverted
    inst.write("MODE INDEPENDENT")
    assert inst.query("MODE?") == "MODE INDEPENDENT"
    inst.write("MODE PHASELOCKED")  # the guide's word; the reply has a hyphen
    assert inst.query("MODE?") == "MODE PHASE-LOCKED"
    inst.write("MODE PHASE-LOCKED")
    sync(inst)
    assert server.snapshot().mode == "PHASE-LOCKED"


def test_reset_restores_the_power_on_state_and_keeps_the_errors(server, inst):
    inst.write("C1:BSWV WVTP,SQUARE,AMP,1;:C1:OUTP ON,PLRT,INVT;:MODE INDEPENDENT")
    inst.write("C1:NOPE 1")
    inst.write("*RST")
    sync(inst)
    s = server.channel_state(1)
    assert (s.function, s.amplitude_vpp, s.output_on, s.inverted) == ("SINE", 4.0, False, False)
    assert server.snapshot().mode == "PHASE-LOCKED"
    assert inst.query("SYST:ERR?") == "-113, Undefined header"
    inst.write("C1:NOPE 1")
    inst.write("*CLS")
    assert inst.query("SYST:ERR?") == "+0, No error"


@pytest.mark.parametrize(("command", "code"), [
    ("C1:BSWV WVTP,SQUARE,FRQ", -109), ("C1:BSWV COLOUR,RED", -108),
    ("C1:BSWV WVTP,NOISE", -224), ("C1:BSWV AMP,loud", -224), ("C3:BSWV AMP,1", -114),
    ("C1:OUTP MAYBE", -108), ("C1:OUTP PLRT,UPSIDE", -224), ("MODE SOMETIMES", -224),
    ("C1:BSWV", -109), ("BSWV?", -113),
])
def test_what_the_sdg_does_not_understand_is_queued(inst, command, code):
    inst.write(command)
    assert inst.query("SYST:ERR?").startswith(f"{code:+d}, ")
    assert inst.query("SYST:ERR?") == "+0, No error"


def test_the_error_queue_overflows_as_the_shared_core_says():
    model = SdgModel()
    for _ in range(QUEUE_SIZE + 3):
        model.execute("C1:NOPE")
    replies = [model.execute("SYST:ERR?") for _ in range(QUEUE_SIZE + 1)]
    assert replies[QUEUE_SIZE - 2] == "-113, Undefined header"
    assert replies[QUEUE_SIZE - 1] == "-350, Queue overflow"
    assert replies[QUEUE_SIZE] == "+0, No error"


def test_faults_drop_delay_and_garble(server, inst):
    server.garble_next_reply()
    garbled = inst.query("*IDN?")  # line noise: every byte flipped, the line still ends
    assert garbled != inst.query("*IDN?") and "Siglent" not in garbled
    server.drop_link()
    with pytest.raises(OSError):
        socket.create_connection((server.host, server.port), timeout=0.5)
    assert not server.link_up
    server.restore_link()
    with socket.create_connection((server.host, server.port), timeout=2.0) as raw:
        raw.sendall(b"MODE?\n")
        assert raw.recv(64) == b"MODE PHASE-LOCKED\n"
    assert ("rx", b"MODE?\n") in server.traffic()
