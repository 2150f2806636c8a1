"""The ``--target`` parser: every well-formed target reads back its number, anything
else is a PlanError naming the text (never another exception)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.plan.model import PlanError
from rig.plan.target import NAMES, parse_target

DIMENSIONLESS = sorted(k for k, (_, unit) in NAMES.items() if not unit)
ALL = sorted(NAMES)

numbers = st.floats(min_value=1e-6, max_value=1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(ALL), x=numbers, pad=st.sampled_from(["", " ", "  "]))
def test_a_percentage_reads_back_as_a_fraction(name, x, pad):
    t = parse_target(f"{pad}{name.upper() if name == 'v*' else name}{pad}:{pad}{x!r}{pad}%")
    assert t.relative and math.isclose(t.value, x / 100.0, rel_tol=1e-12)
    assert t.parameter == NAMES[name][0]


@settings(max_examples=100, deadline=None)
@given(name=st.sampled_from(DIMENSIONLESS), x=numbers)
def test_a_bare_number_is_an_absolute_error_of_a_dimensionless_quantity(name, x):
    t = parse_target(f"{name}: {x!r}")
    assert not t.relative and math.isclose(t.value, x, rel_tol=1e-12)


@settings(max_examples=60, deadline=None)
@given(x=numbers)
def test_a_velocity_error_with_its_unit_is_in_si(x):
    t = parse_target(f"V*: {x!r} mm/s")
    assert not t.relative and math.isclose(t.value, x * 1e-3, rel_tol=1e-9)


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=40))
def test_any_text_is_a_target_or_a_plan_error_naming_it(text):
    try:
        t = parse_target(text)
    except PlanError as exc:
        assert str(exc).startswith("--target"), exc
    else:
        assert t.value > 0 and math.isfinite(t.value)


def test_a_qualifier_picks_some_fits():
    t = parse_target("beta [0 %, all velocities]: 0.01")
    assert t.qualifier == "0 %, all velocities" and t.parameter == "beta"
    assert parse_target("V* (V->0): 3 %").parameter == "V* (V -> 0)"


@pytest.mark.parametrize("text", ["V*: two", "V*: 2 %%", "V*: 0 %", "beta: nan", ": 2 %",
                                  "V*: 2 parsecs", "beta: 2 m"])
def test_malformed_targets(text):
    with pytest.raises(PlanError, match="--target"):
        parse_target(text)
