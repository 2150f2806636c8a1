"""Property tests of the simulated 33522B's SCPI parser, on the model (no sockets)."""

from __future__ import annotations

import math
import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simulators.fgen33500.instrument import InstrumentModel
from simulators.scpi.syntax import (
    ScpiError,
    compile_pattern,
    format_nr3,
    match_header,
    parse_header,
    parse_number,
    split_outside_quotes,
)

NR3_FORM = re.compile(r"[+-]\d\.\d{14}E[+-]\d{2,3}")


def spellings(long: str) -> st.SearchStrategy[str]:
    """Short or long form of a mnemonic, in any mix of cases."""
    short = "".join(c for c in long if c.isupper() or c.isdigit())
    def recase(word: str) -> st.SearchStrategy[str]:
        flags = st.lists(st.booleans(), min_size=len(word), max_size=len(word))
        return flags.map(lambda ups: "".join(
            c.upper() if u else c.lower() for c, u in zip(word, ups, strict=True)))

    return st.sampled_from([short, long]).flatmap(recase)


@st.composite
def frequency_headers(draw: st.DrawFn) -> str:
    parts = []
    if draw(st.booleans()):
        parts.append(draw(spellings("SOURce")) + draw(st.sampled_from(["", "1"])))
    parts.append(draw(spellings("FREQuency")))
    if draw(st.booleans()):
        parts.append(draw(spellings("CW")))
    return draw(st.sampled_from(["", ":"])) + ":".join(parts)


@given(frequency_headers())
def test_any_header_spelling_addresses_the_same_setting(header):
    model = InstrumentModel()
    model.execute(f"{header} 432.5")
    assert model.execute(f"{header}?") == format_nr3(432.5)
    assert model.execute("SYST:ERR?") == '+0,"No error"'


@given(st.sampled_from(["SOURce", "OUTPut", "VOLTage", "FUNCtion"]).flatmap(spellings))
def test_pattern_nodes_accept_every_spelling(word):
    pattern = compile_pattern("[SOURce#]:OUTPut#:VOLTage:FUNCtion")
    nodes = parse_header(word).nodes
    found = [p for p in pattern if p.accepts(*nodes[0])]
    assert len(found) == 1


@given(st.floats(min_value=1e-6, max_value=30e6, allow_nan=False))
def test_any_frequency_in_range_round_trips_through_nr3(freq):
    model = InstrumentModel()
    model.execute(f"FUNC SQU;FREQ {freq!r}")
    reply = model.execute("FREQ?")
    assert NR3_FORM.fullmatch(reply)
    assert math.isclose(float(reply), freq, rel_tol=1e-14)
    assert model.execute("SYST:ERR?") == '+0,"No error"'


@given(st.floats(min_value=-1e308, max_value=1e308, allow_nan=False))
def test_nr3_of_any_float_parses_back(value):
    text = format_nr3(value)
    assert NR3_FORM.fullmatch(text)
    assert math.isclose(parse_number(text), value, rel_tol=1e-14, abs_tol=0.0)


@given(st.integers(min_value=-10**9, max_value=10**9), st.integers(min_value=-5, max_value=5))
def test_integer_decimal_and_exponent_forms_agree(mantissa, exponent):
    value = mantissa * 10.0**exponent
    forms = [f"{value:.20f}", f"{value:e}", f"{value:E}", repr(value)]
    if exponent >= 0:
        forms.append(str(mantissa * 10**exponent))
    parsed = [parse_number(f) for f in forms]
    for p in parsed:
        assert math.isclose(p, value, rel_tol=1e-6, abs_tol=1e-12)


@given(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False),
       st.sampled_from([("KHZ", 1e3), ("MHZ", 1e6), ("HZ", 1.0), ("khz", 1e3)]))
def test_suffix_multiplies_case_insensitively(value, suffix):
    name, factor = suffix
    got = parse_number(f"{value!r} {name}", {"HZ": 1.0, "KHZ": 1e3, "MHZ": 1e6})
    assert math.isclose(got, value * factor, rel_tol=1e-15, abs_tol=1e-300)


@settings(max_examples=200)
@given(st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=126), max_size=60))
def test_no_message_crashes_the_instrument(message):
    model = InstrumentModel()
    reply = model.execute(message)
    assert reply is None or isinstance(reply, str)
    assert model.execute("*IDN?").startswith("Agilent Technologies,33522B,")
    assert model.snapshot().errors_queued <= 20


@given(st.lists(st.sampled_from(["A", "b c", '"x;y"', "'p;q'", " "]), max_size=8))
def test_split_ignores_separators_inside_strings(pieces):
    text = ";".join(pieces)
    assert split_outside_quotes(text, ";") == (pieces if pieces else [""])


def test_mnemonic_that_is_neither_short_nor_long_form_is_unknown():
    pattern = compile_pattern("[SOURce#]:FREQuency")
    assert match_header(pattern, parse_header("FREQU").nodes) is None
    assert match_header(pattern, parse_header("SOUR2:FREQ").nodes) == {"SOUR": 2, "FREQ": None}


@pytest.mark.parametrize("token", ["1..2", "--3", "4e", "$"])
def test_malformed_numbers_raise(token):
    with pytest.raises(ScpiError):
        parse_number(token)
