"""Byte transcripts of the 33522B driver against a scripted resource (no simulator).

The script holds the exact bytes the driver must put on the wire and the exact reply
bytes an instrument sends back; a fake resource manager stands in for pyvisa-py.
"""

from __future__ import annotations

import math

import pytest

from drivers.fgen33500 import GarbledReply, Generator33500, GeneratorConfig, GeneratorRefused
from rig.errors import LinkDown

RESOURCE = "TCPIP::192.0.2.7::5025::SOCKET"


class ScriptedResource:
    """Checks every message against the script; answers queries with the scripted bytes."""

    def __init__(self, script: list, options: dict) -> None:
        self.script = script
        self.options = options
        self.closed = False
        self._pending: bytes | None = None

    def write(self, message: str) -> int:
        data = (message + self.options["write_termination"]).encode("ascii")
        step = self.script.pop(0)
        if isinstance(step, BaseException):
            raise step
        expected, self._pending = step
        assert data == expected
        return len(data)

    def read(self) -> str:
        reply, self._pending = self._pending, None
        assert reply is not None, "read with no reply due: the instrument would time out"
        terminator = self.options["read_termination"].encode("ascii")
        assert reply.endswith(terminator)
        return reply[: -len(terminator)].decode(self.options.get("encoding", "ascii"))

    def query(self, message: str) -> str:
        self.write(message)
        return self.read()

    def close(self) -> None:
        self.closed = True


class ScriptedManager:
    def __init__(self, script: list) -> None:
        self.script = script
        self.opened: list[ScriptedResource] = []

    def open_resource(self, name: str, **options) -> ScriptedResource:
        assert name == RESOURCE
        resource = ScriptedResource(self.script, options)
        self.opened.append(resource)
        return resource


def driver(script: list, **changes) -> tuple[Generator33500, ScriptedManager]:
    rm = ScriptedManager(script)
    return Generator33500(GeneratorConfig(resource=RESOURCE, **changes), rm), rm


def test_session_options_are_the_ones_pyvisa_py_needs():
    gen, rm = driver([(b"*IDN?\n", b"Keysight Technologies,33522B,MY1,5.0\n")], timeout=1.5)
    assert gen.identity().vendor == "Keysight Technologies"
    assert rm.opened[0].options == {"read_termination": "\n", "write_termination": "\n",
                                    "timeout": 1500}


def test_safe_state_bytes():
    gen, rm = driver([(b"OUTP1 OFF\n", None), (b"OUTP2 OFF\n", None),
                      (b"OUTP1?;OUTP2?\n", b"0;0\n"), (b"SYST:ERR?\n", b'+0,"No error"\n')])
    assert gen.safe_state().confirmed is True
    assert rm.script == []


def test_safe_state_reports_an_output_still_on():
    gen, _ = driver([(b"OUTP1 OFF\n", None), (b"OUTP2 OFF\n", None),
                     (b"OUTP1?;OUTP2?\n", b"0;1\n"), (b"SYST:ERR?\n", b'+0,"No error"\n')])
    assert gen.safe_state().confirmed is False
    assert "still reads ON" in str(gen.last_fault)


CH1_QUERY = (b"SOUR1:FUNC?;SOUR1:FREQ?;SOUR1:VOLT?;SOUR1:VOLT:OFFS?;SOUR1:FUNC:SQU:DCYC?;"
             b"SOUR1:PHAS?;OUTP1:POL?;OUTP1?;OUTP1:LOAD?;SOUR1:VOLT:LIM:LOW?;"
             b"SOUR1:VOLT:LIM:HIGH?;SOUR1:VOLT:LIM:STAT?;SOUR1:VOLT:UNIT?\n")
CH1_REPLY = (b"SQU;+4.00000000000000E+02;+2.00000000000000E+00;+0.00000000000000E+00;"
             b"+5.00000000000000E+01;+0.00000000000000E+00;NORM;1;+9.90000000000000E+37;"
             b"-5.00000000000000E+00;+5.00000000000000E+00;1;VPP\n")


def test_settings_parse_every_field():
    gen, _ = driver([(CH1_QUERY, CH1_REPLY)], channels=[1])
    (one,) = gen.settings().channels
    assert (one.function, one.frequency, one.amplitude_vpp, one.duty_cycle) == (
        "SQU", 400.0, 2.0, 50.0)
    assert one.output_on and one.limit_on and not one.polarity_inverted
    assert math.isinf(one.load) and (one.limit_low, one.limit_high) == (-5.0, 5.0)


def test_short_compound_reply_is_garbled():
    gen, rm = driver([(CH1_QUERY, b"SQU;+4.00000000000000E+02\n")], channels=[1])
    with pytest.raises(GarbledReply, match="expected 13 answers"):
        gen.settings()
    assert rm.opened[0].closed  # the stream may be out of step: start a fresh session


def test_a_broken_pipe_reopens_once_and_retries():
    gen, rm = driver([BrokenPipeError(32, "Broken pipe"),
                      (b"*IDN?\n", b"Agilent Technologies,33522B,MY9,4.0\n")])
    assert gen.identity().serial == "MY9"
    assert len(rm.opened) == 2 and rm.opened[0].closed


def test_two_failures_are_link_down():
    gen, _ = driver([ConnectionRefusedError(111, "refused"), ConnectionResetError(104, "reset")])
    with pytest.raises(LinkDown, match=r"192\.0\.2\.7.*ConnectionResetError"):
        gen.identity()


def test_one_queued_error_is_reported_with_its_code():
    ch = [1]
    readback = [(CH1_QUERY, CH1_REPLY.replace(b"NORM;1", b"NORM;0"))]
    configure = [(b"*RST\n", None), (b"*CLS\n", None), (b"OUTP1 OFF\n", None),
                 (b"OUTP1:LOAD INF\n", None), (b"SOUR1:FUNC SQU\n", None),
                 (b"SOUR1:VOLT:UNIT VPP\n", None), (b"SOUR1:FUNC:SQU:DCYC 50\n", None),
                 (b"SOUR1:VOLT:OFFS 0\n", None), (b"SOUR1:VOLT 2\n", None),
                 (b"SOUR1:FREQ 400\n", None), (b"SOUR1:VOLT:LIM:HIGH 5\n", None),
                 (b"SOUR1:VOLT:LIM:LOW -5\n", None), (b"SOUR1:VOLT:LIM:STAT ON\n", None),
                 (b"OUTP1:POL NORM\n", None), (b"SOUR1:PHAS 0\n", None),
                 (b"SYST:ERR?\n", b'+0,"No error"\n'), *readback]
    drive = [(b"SOUR1:VOLT 3\n", None),
             (b"SYST:ERR?\n", b'-222,"Data out of range;value clipped to upper limit"\n'),
             (b"SYST:ERR?\n", b'+0,"No error"\n'), *readback]
    gen, rm = driver(configure + drive, channels=ch, amplitude_vpp=2.0)
    assert gen.configure().amplitude_vpp == 2.0
    with pytest.raises(GeneratorRefused) as info:
        gen.set_drive(3.0)
    assert info.value.code == -222 and "value clipped to upper limit" in str(info.value)
    assert rm.script == []
