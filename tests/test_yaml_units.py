"""YAML with line numbers and quantities with units: the edges where people type."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.errors import ConfigError
from rig.units import to_si
from rig.yamlsource import load, loads

DOC = """\
rig: sim
stage:
  port: socket://127.0.0.1:5555
  travel: [0 mm, 50 mm]
generator:
  frequency: 400 Hz
"""


def test_every_key_path_knows_its_line():
    data, src = loads(DOC, "rigs/sim.yaml")
    assert data["stage"]["travel"] == ["0 mm", "50 mm"]
    assert src.line(("stage", "port")) == 3
    assert src.line(("stage", "travel", 1)) == 4
    assert src.line(("generator", "frequency")) == 6
    assert src.where(("stage", "travel", 1)) == "rigs/sim.yaml:4 stage.travel[1]"
    # A key that is missing points at its enclosing section.
    assert src.where(("generator", "voltage")) == "rigs/sim.yaml:5 generator.voltage"


def test_syntax_error_names_file_and_line():
    with pytest.raises(ConfigError, match=r"bad\.yaml:3: not valid YAML: mapping values"):
        loads("a: 1\nb: 2\nc: d: e\n", "bad.yaml")


def test_duplicate_key_is_refused_with_its_line():
    with pytest.raises(ConfigError, match=r"dup\.yaml:3: key 'stage\.port' appears twice"):
        loads("stage:\n  port: a\n  port: b\n", "dup.yaml")


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load(tmp_path / "nope.yaml")


@pytest.mark.parametrize("text,unit,si", [
    ("33 um/s", "m/s", 33e-6), ("4 h", "s", 14400.0), ("13 mm", "m", 0.013),
    ("60 %", "", 0.6), ("0.2 g", "m/s**2", 0.2 * 9.80665), ("10 Vpp", "V", 10.0),
    ("400 Hz", "Hz", 400.0), ("1 min", "s", 60.0), ("5 mm/s", "m/s", 5e-3), (0, "m", 0.0),
    (0.25, "", 0.25),
])
def test_quantities_as_people_write_them(text, unit, si):
    assert to_si(text, unit) == pytest.approx(si, rel=1e-12)


@pytest.mark.parametrize("text,unit", [("5 kg", "m"), ("fast", "m/s"), ("3 parsecs/s", "s"),
                                       (None, "m"), (True, "m"), ("inf m", "m")])
def test_bad_quantities_name_where_they_are(text, unit):
    with pytest.raises(ConfigError, match=r"^p\.yaml:9 pull\.velocity: "):
        to_si(text, unit, where="p.yaml:9 pull.velocity")


@settings(max_examples=60, deadline=None, derandomize=True)
@given(value=st.floats(1e-9, 1e9), prefix=st.sampled_from(["", "m", "u", "k", "n"]))
def test_prefixed_lengths_round_trip(value, prefix):
    scale = {"": 1.0, "m": 1e-3, "u": 1e-6, "k": 1e3, "n": 1e-9}[prefix]
    got = to_si(f"{value!r} {prefix}m", "m")
    assert math.isclose(got, value * scale, rel_tol=1e-12)
