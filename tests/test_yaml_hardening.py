"""The loader's limits and the quantity grammar, at the unit level."""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig import units, yamlsource
from rig.errors import ConfigError
from rig.units import to_si
from rig.yamlsource import load, loads

MAX_BYTES, MAX_DEPTH, MAX_NODES = 1 << 20, 32, 100_000  # docs/protocols.md


def _error(text: str) -> str:
    t0 = time.perf_counter()
    with pytest.raises(ConfigError) as err:
        loads(text, "f.yaml")
    assert time.perf_counter() - t0 < 10.0  # a hang (a timing goal would flake under load)
    return str(err.value)


def test_the_documented_limits_are_the_loaders():
    assert (yamlsource.MAX_BYTES, yamlsource.MAX_DEPTH, yamlsource.MAX_NODES) == (
        MAX_BYTES, MAX_DEPTH, MAX_NODES)


def test_the_depth_limit_is_exact():
    assert loads("a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1), "f.yaml")[0]
    message = _error("a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH)
    assert message.startswith("f.yaml:1 a[0][0][0][0][0]...: nested more than 32 levels")


def test_the_node_limit_counts_aliases_and_plain_values():
    ok = "a: [" + ",".join(["1"] * (MAX_NODES - 3)) + "]"  # + the root, the key, the list
    assert len(loads(ok, "f.yaml")[0]["a"]) == MAX_NODES - 3
    assert "more than 100000 keys and values" in _error("a: [" + ",".join(["1"] * MAX_NODES) + "]")
    tree = "a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n" + "".join(
        f"{k}: &{k} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
        for p, k in zip("abcd", "bcde", strict=True))  # 10**5 values once expanded
    assert "(aliases expanded)" in _error(tree)


def test_an_alias_is_a_copy_with_the_lines_of_its_anchor():
    data, src = loads("base: &b\n  rate_hz: 100\n  mode: x\nother: *b\n", "f.yaml")
    assert data["other"] == data["base"] and data["other"] is not data["base"]
    assert src.line(("other", "rate_hz")) == 2 and src.line(("other",)) == 4


@pytest.mark.parametrize(("text", "expected"), [
    ("a: &a [*a]\n", "f.yaml:1 a[0]: alias *a refers to a node that contains it"),
    ("a: *zz\n", "f.yaml:1 a: alias *zz has no anchor &zz before it"),
    ("? [a, b]\n: c\n", "f.yaml:1: a key must be a plain value"),
    ("a: 1\n---\nb: 2\n", "f.yaml:2: a second YAML document ('---')"),
    ("a: !!int 1.5\n", "f.yaml:1 a: '1.5' is not a valid !!int"),
    ("a: !!bool maybe\n", "f.yaml:1 a: 'maybe' is not a valid !!bool"),
    (f"a: {2**63}\n", "f.yaml:1 a: the integer '9223372036854775808' does not fit in 64 bits"),
    ("a: " + "9" * 5000 + "\n", "f.yaml:1 a: the integer '9999"),
    (f"{'k' * 300}: 1\n", "f.yaml:1: a key of 300 characters (at most 256)"),
    ("a: b\nc: \x1b[31m\n", "f.yaml:2: not valid YAML: the character #x001b is not allowed"),
    ("a: b\nc: caf\udce9\n", "f.yaml:2: not UTF-8 text"),
])
def test_what_the_loader_refuses_it_names_by_line(text, expected):
    assert _error(text).startswith(expected)


def test_core_tags_and_plain_scalars_keep_their_meaning():
    data, _ = loads("a: !!int '12'\nb: !!str 3\nc: 2001-12-14\nd: .inf\ne: ~\nf: yes\n"
                    "g: !!float 1\nh: <<\ni: !!null x\nj: ! 12\n", "f.yaml")
    assert data == {"a": 12, "b": "3", "c": "2001-12-14", "d": math.inf, "e": None, "f": True,
                    "g": 1.0, "h": "<<", "i": None, "j": "12"}


def test_a_file_over_the_size_limit_is_refused_without_reading_it_all(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"a: 1\n" + b"# padding\n" * (MAX_BYTES // 10 + 10))
    with pytest.raises(ConfigError, match=r"big\.yaml:\d+: larger than 1048576 bytes"):
        load(path)
    with pytest.raises(ConfigError, match=r"f\.yaml:\d+: larger than 1048576 bytes"):
        loads("#" * (MAX_BYTES + 1), "f.yaml")


# ---- quantities: a number and a unit, no arithmetic ---------------------------------------
@pytest.mark.parametrize(("text", "unit", "si"), [
    ("4 h", "s", 14400.0), ("33 um/s", "m/s", 33e-6), ("33 µm/s", "m/s", 33e-6),
    ("33 μm/s", "m/s", 33e-6), ("1e-5 m/s", "m/s", 1e-5), ("10 min", "s", 600.0),
    ("-30 s", "s", -30.0), ("60 %", "", 0.6), ("0.2 g", "m/s**2", 0.2 * 9.80665),
    ("3 Vpp", "V", 3.0), ("400 Hz", "Hz", 400.0), ("200 g", "kg", 0.2), ("13 mm", "m", 0.013),
    ("6e-5 m**2", "m**2", 6e-5), ("2600 kg/m**3", "kg/m**3", 2600.0), ("1e5 N/m", "N/m", 1e5),
    ("5 s^-1", "Hz", 5.0), ("2 m·s^-1", "m/s", 2.0), ("2 m * s**-1", "m/s", 2.0),
    ("1/s", "Hz", 1.0), ("+.5 kHz", "Hz", 500.0), ("0", "Hz", 0.0), (" 7 mm ", "m", 7e-3),
])
def test_every_form_the_project_uses_still_reads(text, unit, si):
    assert to_si(text, unit) == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text", ["9**9**9 m", "9**9**9", "2*3 mm", "(1 + 2) mm", "10**9 m",
                                  "mm"])
def test_arithmetic_is_refused_not_evaluated(text):
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"^w: cannot read "):  # before: '2*3 mm' was 6 mm,
        to_si(text, "m", where="w")                              # and 9**9**9 never ended
    assert time.perf_counter() - t0 < 5.0  # a hang: 9**9**9 never ended


@pytest.mark.parametrize("text", ["1 m**99", "1 m**2**9", "1 m/", "1 m**0.5", "1e3e3 m",
                                  "0x10 m", "1 ℓ", "1 m; import os", "1 " + "m*" * 40 + "m"])
def test_odd_unit_forms_stay_refused(text):
    with pytest.raises(ConfigError, match=r"^w: "):
        to_si(text, "m", where="w")


def test_a_quantity_is_parsed_into_a_number_and_unit_terms():
    assert units.parse_quantity("2600 kg/m**3") == (2600.0, (("kg", 1), ("m", -3)))
    assert units.parse_quantity("-1.5e-3") == (-1.5e-3, ())


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.text(alphabet="0123456789.eE+-*/^·% msgkHzVpuµ()", max_size=30),
       st.sampled_from(["m", "s", "m/s", "Hz", "", "m/s**2", "kg"]))
def test_any_short_text_is_a_value_or_a_config_error_at_once(text, unit):
    t0 = time.perf_counter()
    try:
        value = to_si(text, unit)
    except ConfigError:
        pass
    else:
        assert math.isfinite(value)
    assert time.perf_counter() - t0 < 5.0  # a hang, not a speed goal
