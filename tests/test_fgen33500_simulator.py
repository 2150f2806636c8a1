"""The simulated 33522B driven by raw pyvisa, as a vendor-style client would use it."""

from __future__ import annotations

import math
import socket
import threading

import pytest
import pyvisa
import pyvisa.errors

from simulators.fgen33500 import Generator33500Server

NR3 = "{:+.14E}".format


@pytest.fixture()
def server():
    with Generator33500Server() as srv:
        yield srv


@pytest.fixture()
def rm():
    manager = pyvisa.ResourceManager("@py")
    yield manager
    manager.close()


@pytest.fixture()
def inst(server, rm):
    res = rm.open_resource(server.resource, read_termination="\n", timeout=1000)
    yield res
    res.close()


def errors(inst) -> list[str]:
    found = []
    while True:
        reply = inst.query("SYST:ERR?")
        if reply.startswith("+0,"):
            return found
        found.append(reply)


def sync(inst) -> None:
    """Writes get no reply: a query makes sure the server has run them."""
    assert inst.query("*OPC?") == "1"


def test_identity_names_vendor_model_and_serial(rm):
    with Generator33500Server(serial="MY12345678", vendor="Keysight Technologies") as srv:
        res = rm.open_resource(srv.resource, read_termination="\n", timeout=1000)
        vendor, model, serial, firmware = res.query("*IDN?").split(",")
        res.close()
    assert (vendor, model, serial) == ("Keysight Technologies", "33522B", "MY12345678")
    assert firmware


def test_compound_queries_answer_in_one_line(inst):
    assert inst.query("*OPC?;SYST:ERR?") == '1;+0,"No error"'
    assert inst.query("FREQ 400;FUNC SQU;FREQ?;FUNC?") == NR3(400.0) + ";SQU"
    # Nothing was left behind for the next read.
    assert inst.query("*OPC?") == "1"


def test_crlf_and_lf_terminations_are_both_accepted(server, rm):
    res = rm.open_resource(server.resource, read_termination="\n", write_termination="\r\n",
                           timeout=1000)
    assert res.query("FREQ?") == NR3(1000.0)
    res.close()
    assert server.traffic()[0] == ("rx", b"FREQ?\r\n")


@pytest.mark.parametrize("text", ["400", "400.000000", "4e2", "4.0E+02", "+400", "0.4 KHZ",
                                  "400HZ", ".4e3"])
def test_number_forms_read_back_in_nr3(inst, text):
    inst.write(f"FREQ {text}")
    assert inst.query("FREQ?") == "+4.00000000000000E+02"


@pytest.mark.parametrize("header", ["SOURce1:FREQuency:CW?", "sour1:freq?", ":SOUR:FREQ?",
                                    "FREQ?", "frequency?", ":freq:cw?"])
def test_header_forms_are_equivalent(inst, header):
    inst.write("SOUR1:FREQ 123")
    assert inst.query(header) == NR3(123.0)


def test_channels_are_independent_and_default_to_one(inst, server):
    inst.write("FREQ 300;SOUR2:FREQ 700")
    assert inst.query("SOUR1:FREQ?;SOUR2:FREQ?") == f"{NR3(300.0)};{NR3(700.0)}"
    assert server.channel_state(2).frequency == 700.0


def test_compound_headers_follow_the_scpi_path_rule(inst, server):
    inst.write("SOUR2:FREQ 300;VOLT 2;:VOLT 3")
    inst.write("VOLT:LIM:HIGH 1;LOW -1")
    assert inst.query("SOUR2:VOLT?;SOUR1:VOLT?;VOLT:LIM:LOW?") == (
        f"{NR3(2.0)};{NR3(3.0)};{NR3(-1.0)}")
    assert errors(inst) == []


def test_min_max_def_numbers(inst):
    inst.write("FUNC SQU;FREQ MAX")
    assert inst.query("FREQ?") == NR3(30e6)
    inst.write("FREQ minimum")
    assert inst.query("FREQ?") == NR3(1e-6)
    inst.write("FREQ DEF")
    assert inst.query("FREQ?") == NR3(1e3)


def test_queries_of_bounds(inst):
    inst.write("FUNC RAMP;VOLT 2")
    assert inst.query("FREQ? MAX;FREQ? MIN;VOLT? MAX;VOLT:OFFS? MAX;PHAS? MIN") == ";".join(
        [NR3(200e3), NR3(1e-6), NR3(10.0), NR3(4.0), NR3(-360.0)])
    inst.write("OUTP:LOAD INF")
    assert inst.query("VOLT? MAX") == NR3(20.0)
    assert errors(inst) == []


def test_dbm_needs_a_finite_load(inst):
    inst.write("FUNC SQU;VOLT 2;VOLT:UNIT DBM")
    assert float(inst.query("VOLT?")) == pytest.approx(10 * math.log10(1.0 / 50 / 1e-3))
    inst.write("OUTP:LOAD INF")
    assert inst.query("VOLT:UNIT?") == "VPP"
    inst.write("VOLT:UNIT DBM")
    assert inst.query("VOLT:UNIT?") == "VPP"
    assert [e.split(",")[0] for e in errors(inst)] == ["-221"]


def test_enums_short_upper_and_booleans(inst):
    inst.write("FUNC square;OUTP1 ON;OUTP2:POL INVerted")
    assert inst.query("FUNC?;OUTP?;OUTP2:POL?;OUTP2?") == "SQU;1;INV;0"
    inst.write("OUTP 0")
    assert inst.query("OUTP1?") == "0"


def test_plain_commands_send_nothing(inst, server):
    inst.write("FREQ 500")
    inst.write("VOLT 1")
    assert inst.query("*OPC?") == "1"
    assert [d for d, _ in server.traffic()] == ["rx", "rx", "rx", "tx"]


def test_reset_defaults_and_keeps_errors(inst, server):
    inst.write("FUNC SQU;FREQ 400;VOLT 2;VOLT:OFFS 1;OUTP ON;OUTP:LOAD INF;FOO")
    inst.write("*RST")
    assert inst.query("FUNC?;FREQ?;VOLT?;VOLT:OFFS?;OUTP?;OUTP2?;OUTP:LOAD?") == ";".join(
        ["SIN", NR3(1e3), NR3(0.1), NR3(0.0), "0", "0", NR3(50.0)])
    assert errors(inst) == ['-113,"Undefined header"']


def test_cls_clears_the_queue(inst):
    inst.write("FOO;BAR")
    inst.write("*CLS")
    assert errors(inst) == []


def test_load_inf_doubles_the_displayed_volts(inst, server):
    inst.write("VOLT 2;VOLT:OFFS 0.5")
    inst.write("OUTP1:LOAD INF")
    assert inst.query("VOLT?;VOLT:OFFS?;OUTP:LOAD?") == (
        f"{NR3(4.0)};{NR3(1.0)};+9.90000000000000E+37")
    state = server.channel_state(1)
    assert math.isinf(state.load) and state.amplitude_vpp == 4.0
    inst.write("OUTP1:LOAD 50")
    assert inst.query("VOLT?") == NR3(2.0)
    assert errors(inst) == []


def test_out_of_range_is_clipped_accepted_and_queued(inst):
    inst.write("VOLT 12")
    assert inst.query("VOLT?") == NR3(10.0)
    inst.write("FREQ 1e-9")
    assert inst.query("FREQ?") == NR3(1e-6)
    assert errors(inst) == ['-222,"Data out of range;value clipped to upper limit"',
                            '-222,"Data out of range;value clipped to lower limit"']


def test_amplitude_offset_conflict_adjusts_with_221(inst):
    inst.write("VOLT 4;VOLT:OFFS 4")
    assert inst.query("VOLT:OFFS?") == NR3(3.0)
    inst.write("VOLT 9")
    assert inst.query("VOLT?") == NR3(4.0)
    assert [e.split(",")[0] for e in errors(inst)] == ["-221", "-221"]


def test_function_change_clips_frequency_with_221(inst):
    inst.write("FUNC SQU;FREQ 1e6;FUNC RAMP")
    assert inst.query("FREQ?") == NR3(200e3)
    assert errors(inst) == ['-221,"Settings conflict;frequency changed due to function"']


def test_voltage_limits_guard_clips_amplitude_and_offset(inst, server):
    inst.write("VOLT:LIM:HIGH 1;VOLT:LIM:LOW -1;VOLT:LIM:STAT ON")
    assert inst.query("VOLT:LIM:HIGH?;VOLT:LIM:LOW?;VOLT:LIM:STAT?") == (
        f"{NR3(1.0)};{NR3(-1.0)};1")
    inst.write("VOLT 4")
    assert inst.query("VOLT?") == NR3(2.0)
    inst.write("VOLT 1;VOLT:OFFS 2")
    assert inst.query("VOLT:OFFS?") == NR3(0.5)
    inst.write("VOLT:HIGH 3")
    high = float(inst.query("VOLT:HIGH?"))
    assert high <= 1.0 + 1e-12
    assert [e.split(",")[0] for e in errors(inst)] == ["-221", "-221", "-221"]
    assert server.channel_state(1).amplitude_vpp / 2 + server.channel_state(1).offset <= 1.0


def test_enabling_limits_clips_present_levels(inst):
    inst.write("VOLT 4;VOLT:LIM:HIGH 1;VOLT:LIM:LOW -1")
    assert errors(inst) == []  # limits off: nothing guarded yet
    inst.write("VOLT:LIM:STAT ON")
    assert inst.query("VOLT?") == NR3(2.0)
    assert errors(inst)[0].startswith("-221,")


def test_limit_on_the_wrong_side_is_refused(inst):
    inst.write("VOLT:LIM:HIGH 1;VOLT:LIM:LOW 2")
    assert inst.query("VOLT:LIM:LOW?") == NR3(-5.0)
    assert errors(inst) == ['-221,"Settings conflict;high limit must be above low limit"']


def test_high_and_low_levels_move_amplitude_and_offset(inst):
    inst.write("VOLT:HIGH 2;VOLT:LOW -1")
    assert inst.query("VOLT?;VOLT:OFFS?") == f"{NR3(3.0)};{NR3(0.5)}"


def test_vrms_unit(inst):
    inst.write("FUNC SQU;VOLT:UNIT VRMS;VOLT 1")
    assert inst.query("VOLT:UNIT?;VOLT?") == "VRMS;" + NR3(1.0)
    inst.write("VOLT:UNIT VPP")
    assert inst.query("VOLT?") == NR3(2.0)


def test_duty_cycle_and_phase(inst):
    inst.write("FUNC:SQU:DCYC 25;PHAS 180;PHAS:SYNC")
    assert inst.query("FUNC:SQU:DCYC?;PHAS?") == f"{NR3(25.0)};{NR3(180.0)}"
    inst.write("FUNC:SQU:DCYC 0;PHAS 400")
    assert inst.query("FUNC:SQU:DCYC?;PHAS?") == f"{NR3(0.01)};{NR3(360.0)}"
    assert len(errors(inst)) == 2


def test_phase_sync_is_visible_to_the_rig(inst, server):
    inst.write("SOUR2:PHAS 180")
    sync(inst)
    assert not server.snapshot().phases_synced
    inst.write("PHAS:SYNC")
    sync(inst)
    assert server.snapshot().phases_synced


def test_polarity_and_tracking_invert_channel_two(inst, server):
    inst.write("OUTP2:POL INV")
    sync(inst)
    assert server.channel_state(2).inverted
    inst.write("OUTP2:POL NORM;FUNC SQU;FREQ 400;VOLT 3;TRAC INV")
    sync(inst)
    state = server.channel_state(2)
    assert state.inverted and state.frequency == 400.0 and state.amplitude_vpp == 3.0
    assert inst.query("TRAC?;SOUR2:FREQ?") == "INV;" + NR3(400.0)
    inst.write("TRAC OFF")
    sync(inst)
    assert not server.channel_state(2).inverted


@pytest.mark.parametrize(
    ("command", "code"),
    [("FOO 1", -113), ("FREQ:BOGUS 3", -113), ("FUNC BLAH", -224), ("OUTP MAYBE", -224),
     ("FUNC 3ABC", -141), ("FREQ 4..2", -102), ("FREQ 4 XYZ", -131), ("FREQ", -109),
     ("FREQ 4,5", -108), ("SOUR3:FREQ 4", -114), ("OUTP0 ON", -114),
     ("FREQ abc", -224), ("FREQ? 3", -108),
     ('FUNC "SQU', -102), ("VOLT 2 HZ", -131), ("SYST:ERR 1", -113)],
)
def test_error_codes_leave_settings_unchanged(inst, server, command, code):
    before = server.snapshot()
    inst.write(command)
    found = errors(inst)
    assert [int(e.split(",")[0]) for e in found] == [code]
    assert server.snapshot() == before


def test_queue_overflow_keeps_19_and_marks_350_last(inst):
    for i in range(25):
        inst.write(f"BOGUS{i}")
    found = errors(inst)
    assert len(found) == 20
    assert found[:19] == ['-113,"Undefined header"'] * 19
    assert found[19] == '-350,"Queue overflow"'


def test_garbage_never_drops_the_link(server, inst):
    raw = socket.create_connection(("127.0.0.1", server.port), timeout=1)
    raw.sendall(b"\x00\xff\xfe;;;:::\r\n" + b"x" * 5000 + b"\n?:*?\n;\n\n")
    raw.sendall(b"*IDN?\n")
    reply = raw.makefile("rb").readline()
    raw.close()
    assert reply.startswith(b"Agilent Technologies,33522B,")
    assert inst.query("*OPC?") == "1"


def test_unanswerable_query_sends_nothing(inst):
    with pytest.raises(pyvisa.errors.VisaIOError):
        inst.timeout = 200
        inst.query("FOO?")
    assert errors(inst) == ['-113,"Undefined header"']


def test_drop_link_refuses_until_restored(server, inst):
    server.drop_link()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", server.port), timeout=1)
    server.restore_link()
    raw = socket.create_connection(("127.0.0.1", server.port), timeout=1)
    raw.sendall(b"*OPC?\n")
    assert raw.makefile("rb").readline() == b"1\n"
    raw.close()


def test_delayed_replies_time_out_the_client(inst, server):
    inst.timeout = 100
    server.delay_replies(0.5)
    with pytest.raises(pyvisa.errors.VisaIOError):
        inst.query("*OPC?")
    server.delay_replies(0)


def test_garbled_reply_is_one_line_of_noise(inst, server):
    server.garble_next_reply()
    inst.encoding = "latin-1"
    noisy = inst.query("*OPC?")
    assert noisy != "1"
    assert inst.query("*OPC?") == "1"


def test_snapshots_never_see_half_a_message(server, rm, inst):
    """Each message runs under the instrument lock: readers see whole settings."""
    done = threading.Event()
    seen = set()

    def read() -> None:
        while not done.is_set():
            state = server.channel_state(1)
            seen.add((state.frequency, state.amplitude_vpp))

    reader = threading.Thread(target=read)
    reader.start()
    try:
        for i in range(60):
            freq, vpp = (100.0, 1.0) if i % 2 else (200.0, 2.0)
            inst.write(f"FREQ {freq};VOLT {vpp}")
        sync(inst)
    finally:
        done.set()
        reader.join()
    assert seen <= {(1000.0, 0.1), (100.0, 1.0), (200.0, 2.0)}
    assert server.channel_state(1).frequency == 100.0
