"""Byte transcripts of the Siglent SDG driver against a scripted resource (no simulator):
the exact bytes the driver puts on the wire, and the replies of a real SDG's shape."""

from __future__ import annotations

import pytest
from test_fgen33500_transcript import RESOURCE, ScriptedManager

from drivers.sdg import SdgConfig, SiglentSdg
from rig.errors import GarbledReply, GeneratorRefused, LinkDown


def driver(script: list, **changes) -> tuple[SiglentSdg, ScriptedManager]:
    rm = ScriptedManager(script)
    return SiglentSdg(SdgConfig(resource=RESOURCE, **changes), rm), rm


C1_OUTP = (b"C1:OUTP?\n", b"C1:OUTP OFF,LOAD,HZ,PLRT,NOR\n")
C1_BSWV = (b"C1:BSWV?\n", b"C1:BSWV WVTP,SQUARE,FRQ,400HZ,PERI,0.0025S,AMP,2V,AMPVRMS,1Vrms,"
                          b"OFST,0V,HLEV,1V,LLEV,-1V,PHSE,0,DUTY,50\n")
NO_ERROR = (b"SYST:ERR?\n", b"+0, No error\n")
CONFIGURE_1 = [(b"*RST\n", None), (b"*CLS\n", None), (b"C1:OUTP OFF,LOAD,HZ,PLRT,NOR\n", None),
               (b"C1:BSWV WVTP,SQUARE,FRQ,400,AMP,2,OFST,0,DUTY,50,PHSE,0\n", None)]


def test_session_options_are_the_ones_pyvisa_py_needs():
    gen, rm = driver([(b"*IDN?\n", b"Siglent Technologies,SDG1062X,SDG1XDC1,1.01.01.33R1\n")],
                     timeout=1.5)
    assert gen.identity().model == "SDG1062X"
    assert rm.opened[0].options == {"read_termination": "\n", "write_termination": "\n",
                                    "timeout": 1500}


def test_configure_of_one_channel_bytes():
    gen, rm = driver([*CONFIGURE_1, NO_ERROR, C1_OUTP, C1_BSWV], channels=[1],
                     amplitude_vpp=2.0)
    (one,) = gen.configure().channels
    assert (one.function, one.frequency, one.amplitude_vpp, one.duty_cycle) == (
        "SQUARE", 400.0, 2.0, 50.0)
    assert not one.output_on and not one.polarity_inverted and rm.script == []


def test_safe_state_bytes():
    gen, rm = driver([(b"C1:OUTP OFF\n", None), (b"C2:OUTP OFF\n", None),
                      (b"C1:OUTP?\n", b"C1:OUTP OFF,LOAD,HZ,PLRT,NOR\n"),
                      (b"C2:OUTP?\n", b"C2:OUTP OFF,LOAD,HZ,PLRT,INVT\n"), NO_ERROR])
    assert gen.safe_state().confirmed is True
    assert rm.script == []


def test_safe_state_reports_an_output_still_on():
    gen, _ = driver([(b"C1:OUTP OFF\n", None), (b"C2:OUTP OFF\n", None),
                     (b"C1:OUTP?\n", b"C1:OUTP OFF,LOAD,HZ,PLRT,NOR\n"),
                     (b"C2:OUTP?\n", b"C2:OUTP ON,LOAD,HZ,PLRT,NOR\n"), NO_ERROR])
    report = gen.safe_state()
    assert report.confirmed is False and "still reads ON" in report.detail
    assert "still reads ON" in str(gen.last_fault)


def test_a_reply_of_another_query_is_garbled_and_the_session_restarts():
    gen, rm = driver([*CONFIGURE_1, NO_ERROR, (b"C1:OUTP?\n", C1_BSWV[1])], channels=[1],
                     amplitude_vpp=2.0)
    with pytest.raises(GarbledReply, match="C1:OUTP"):
        gen.configure()
    assert rm.opened[0].closed


@pytest.mark.parametrize("reply", [b"C1:BSWV WVTP,SQUARE,FRQ,400V,AMP,2V,OFST,0V,PHSE,0,DUTY,50\n",
                                   b"C1:BSWV WVTP,SQUARE,FRQ,400HZ,AMP,2V,OFST\n",
                                   b"C1:BSWV WVTP,SQUARE,FRQ,400HZ,OFST,0V,PHSE,0,DUTY,50\n"])
def test_a_wrong_unit_a_missing_value_or_key_is_garbled(reply):
    gen, _ = driver([C1_OUTP, (b"C1:BSWV?\n", reply)], channels=[1])
    with pytest.raises(GarbledReply):
        gen.settings()


def test_an_error_in_scpi_s_quoted_form_is_read_and_reported_with_its_code():
    drive = [(b"C1:BSWV AMP,3\n", None), (b"SYST:ERR?\n", b'-222,"Data out of range"\n'),
             NO_ERROR, C1_OUTP, C1_BSWV]
    gen, rm = driver([*CONFIGURE_1, NO_ERROR, C1_OUTP, C1_BSWV, *drive], channels=[1],
                     amplitude_vpp=2.0)
    gen.configure()
    with pytest.raises(GeneratorRefused) as info:
        gen.set_drive(3.0)
    assert info.value.code == -222 and info.value.errors == ((-222, "Data out of range"),)
    assert rm.script == []


def test_a_broken_pipe_reopens_once_and_two_failures_are_link_down():
    gen, rm = driver([BrokenPipeError(32, "Broken pipe"),
                      (b"*IDN?\n", b"Siglent Technologies,SDG2042X,S1,2.01\n")])
    assert gen.identity().serial == "S1"
    assert len(rm.opened) == 2 and rm.opened[0].closed
    gen, _ = driver([ConnectionRefusedError(111, "refused"), ConnectionResetError(104, "reset")])
    with pytest.raises(LinkDown, match=r"192\.0\.2\.7.*ConnectionResetError"):
        gen.identity()
