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


# ---- the search: repeats and velocities per vibration level ------------------------------
from pathlib import Path  # noqa: E402

from rig.cli import main  # noqa: E402
from rig.plan import design, forecast, sim_model  # noqa: E402
from rig.plan.design import Variant, load_variant, variant_data  # noqa: E402
from rig.plan.levels import LevelChoice, split_steps  # noqa: E402
from rig.plan.search import search, velocity_sets  # noqa: E402
from rig.protocol.load import load_protocol  # noqa: E402
from rig.protocol.rigload import sim_rig_config  # noqa: E402
from rig.steps.prepare import Prepare  # noqa: E402
from rig.steps.tare import Tare  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "protocols" / "demo.yaml"


def _sweep(levels=("0 %", "100 %"), name=None):
    body = {"over": {"vibration": list(levels), "velocity": ["1 um/s", "10 um/s", "1 mm/s"]},
            "repeats": 5, "order": "shuffled", "seed": 3,
            "each": [{"prepare": {"vibration": "100 %", "duration": "4 h"}}, {"tare": {}},
                     {"pull": {"intruder": "wire", "distance": "20 mm"}}]}
    if name:
        body["name"] = name
    return [{"home": {}}, {"sweep": body}]


def test_levels_that_differ_split_the_sweep_in_the_written_order():
    choices = (LevelChoice("0 %", 7, (1e-6, 1e-3)), LevelChoice("100 %", 2, None))
    out = split_steps(_sweep(name="curve"), choices, lambda v: f"{v * 1e6:g} um/s")
    assert out[0] == {"home": {}} and len(out) == 3
    a, b = out[1]["sweep"], out[2]["sweep"]
    assert a["over"] == {"vibration": ["0 %"], "velocity": ["1 um/s", "1000 um/s"]}
    assert a["repeats"] == 7 and b["repeats"] == 2
    assert b["over"]["velocity"] == ["1 um/s", "10 um/s", "1 mm/s"]  # kept
    for s in (a, b):  # the unit's steps, the order and the seed are the sweep's own
        assert s["each"] == _sweep()[1]["sweep"]["each"]
        assert s["order"] == "shuffled" and s["seed"] == 3
    assert (a["name"], b["name"]) == ("curve-0pct", "curve-100pct")


def test_levels_that_agree_keep_the_sweep_whole():
    choices = (LevelChoice("0%", 4, None), LevelChoice("100 %", 4, None))
    out = split_steps(_sweep(), choices, str)
    assert len(out) == 2 and out[1]["sweep"]["repeats"] == 4
    assert out[1]["sweep"]["over"]["vibration"] == ["0 %", "100 %"]


def test_velocity_sets_are_log_even_subsets_of_the_grid_and_more():
    grid = (1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4)
    sets = velocity_sets(grid)
    assert grid in sets and len(set(sets)) == len(sets)
    subsets = [s for s in sets if set(s) <= set(grid)]
    assert all(len(s) >= 2 and list(s) == sorted(s) for s in sets)
    assert (1e-6, 1e-5, 1e-4) in subsets and (1e-6, 1e-4) in subsets
    assert any(len(s) > len(grid) for s in sets)  # more velocities over the range


@pytest.fixture(scope="module")
def demo():
    return load_protocol(DEMO, rig=sim_rig_config())


def test_a_per_level_variant_is_a_valid_protocol_with_its_own_repeats_per_level(demo):
    v = Variant(per_level=(LevelChoice("0 %", 1, (1e-4, 1e-3)), LevelChoice("100 %", 3, None)))
    p = load_variant(demo, v, sim_rig_config())
    reps = {}
    for s in design(p):
        reps.setdefault(s.vibration, set()).add((round(s.velocity_m_s, 9), s.repeats))
    assert reps["0 %"] == {(1e-4, 1), (1e-3, 1)}
    assert {r for _, r in reps["100 %"]} == {3} and len(reps["100 %"]) == 3
    # the preparation and the tare are the protocol's own, untouched
    kinds = [type(st) for u in p.units for st in u.steps]
    assert kinds.count(Prepare) == 1 and kinds.count(Tare) == 1
    assert variant_data(demo.text, str(demo.path), v)["steps"][:2] == \
        variant_data(demo.text, str(demo.path), Variant())["steps"][:2]
    assert p.estimated_s < demo.estimated_s  # validate's estimate of the new text


def test_per_level_search_is_no_dearer_than_one_choice_for_all_levels(demo):
    model = sim_model()
    from rig.plan.target import parse_target

    targets = [parse_target("V*: 1.9 %")]
    common = dict(draws=20, seed=0, max_repeats=4)
    apart = search(demo, model, targets, sim_rig_config(), **common)
    together = search(demo, model, targets, sim_rig_config(),
                      allowed=("repeats", "distance", "velocities"), **common)
    assert apart.best is not None and together.best is not None
    assert all(c.met for c in apart.checks) and all(c.met for c in together.checks)
    assert apart.best.rig_time_s <= together.best.rig_time_s
    per = {c.level: c for c in apart.best.variant.per_level}
    assert set(per) == {"0 %", "100 %"}  # the levels themselves are kept
    # V* reads only the top level: the 0 % level, targeted by nothing, gets the least
    assert (per["0 %"].repeats, len(per["0 %"].velocities)) <= \
        (per["100 %"].repeats, len(per["100 %"].velocities))
    a, b = together.best.variant.per_level
    assert (a.repeats, a.velocities) == (b.repeats, b.velocities)
    # its own forecast, re-done from its protocol, meets the target
    p = load_variant(demo, apart.best.variant, sim_rig_config())
    assert forecast(design(p), model, draws=20, seed=0).get("V* [wire 100 %]").relative \
        <= 0.019


def test_keep_fits_keeps_every_fit_and_the_proposal_validates(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(DEMO), "--sim", "--draws", "20", "--no-variations",
                 "--max-repeats", "4", "--keep-fits", "--target", "V*: 1.9 %",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "no longer makes" not in text
    (proposed,) = out.glob("*-proposed.yaml")
    assert main(["validate", str(proposed), "--sim"]) == 0
    plan = load_protocol(proposed, rig=sim_rig_config())
    fc = forecast(design(plan), sim_model(), draws=20, seed=0)
    for key in ("beta [wire 0 %, all velocities]", "V* [wire 100 %]"):
        assert fc.get(key) is not None and fc.get(key).fitted == 20, key


def test_the_log_law_s_value_is_targeted_by_its_report_name_or_the_old_one():
    from rig.plan.target import parse_target

    assert parse_target("mu_eff(V0): 0.02").parameter == "mu_eff(V0)"
    assert parse_target("mu0: 0.02").parameter == "mu_eff(V0)"  # the report renamed it
