"""rig plan --target: ends-weighted repeats (the ends of a level's velocities pulled more
often than the interior) and a search that a screen's unlucky draws do not mislead."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

pytest.importorskip("numpy")

import rig.plan.search as search_mod
import rig.plan.variations as variations_mod
from rig.cli import main
from rig.plan import design, forecast, sim_model
from rig.plan.design import Variant, load_variant
from rig.plan.forecast import Forecast, Quantity
from rig.plan.levels import LevelChoice, split_steps
from rig.plan.search import search
from rig.plan.target import parse_target
from rig.protocol.load import load_protocol
from rig.protocol.rigload import sim_rig_config

ENDS = Path(__file__).resolve().parent / "protocols" / "ends-wire.yaml"
UM = 1e-6


def _sweep(name="curve"):
    return [{"sweep": {
        "over": {"vibration": ["0 %", "100 %"],
                 "velocity": ["10 um/s", "1 um/s", "100 um/s", "1 mm/s"]},
        "repeats": 5, "order": "shuffled", "seed": 3, "name": name,
        "each": [{"prepare": {"vibration": "100 %", "duration": "4 h"}}, {"tare": {}},
                 {"pull": {"intruder": "wire", "distance": "20 mm"}}]}}]


def test_ends_weighted_level_runs_its_ends_and_its_interior_as_sweeps_of_their_own():
    choices = (LevelChoice("0 %", 9, None, 1), LevelChoice("100 %", 3, None))
    out = split_steps(_sweep(), choices, str)
    assert [s["sweep"]["name"] for s in out] == ["curve-0pct-ends", "curve-0pct-interior",
                                                 "curve-100pct"]
    ends, interior, top = (s["sweep"] for s in out)
    # the ends by value, not by the written order; the interior between them
    assert ends["over"] == {"vibration": ["0 %"], "velocity": ["1 um/s", "1 mm/s"]}
    assert interior["over"]["velocity"] == ["10 um/s", "100 um/s"]
    assert (ends["repeats"], interior["repeats"], top["repeats"]) == (9, 1, 3)
    for s in (ends, interior, top):  # the unit's steps, the order and the seed kept
        assert s["each"] == _sweep()[0]["sweep"]["each"]
        assert (s["order"], s["seed"]) == ("shuffled", 3)


def test_ends_weighting_of_every_level_alike_keeps_the_levels_together():
    choices = (LevelChoice("0 %", 6, None, 2), LevelChoice("100 %", 6, None, 2))
    out = split_steps(_sweep(), choices, str)
    assert [s["sweep"]["over"]["vibration"] for s in out] == [["0 %", "100 %"]] * 2
    assert [s["sweep"]["repeats"] for s in out] == [6, 2]
    # two velocities have no interior: the choice is plain repeats
    two = split_steps(_sweep(), (LevelChoice("0 %", 6, (1 * UM, 1e-3), 1),
                                 LevelChoice("100 %", 6, (1 * UM, 1e-3), 1)), str)
    assert len(two) == 1 and two[0]["sweep"]["repeats"] == 6
    assert two[0]["sweep"]["over"]["velocity"] == [str(1 * UM), "0.001"]


def test_an_ends_weighted_variant_is_a_valid_protocol_that_pulls_as_described():
    rig = sim_rig_config()
    plan = load_protocol(ENDS, rig=rig)
    v = Variant(per_level=(LevelChoice("0 %", 5, (10 * UM, 100 * UM, 1e-3), 1),))
    p = load_variant(plan, v, rig)
    assert {round(s.velocity_m_s, 9): s.repeats for s in design(p)} == {
        round(10 * UM, 9): 5, round(100 * UM, 9): 1, round(1e-3, 9): 5}
    assert "ends (10 um/s, 1 mm/s) x5, interior (100 um/s) x1" in v.describe()


def test_rig_plan_finds_ends_weighting_where_it_is_cheaper_and_says_so(tmp_path, capsys):
    """A log law at one level, a unit's preparation dearer than its pull: the slope in
    ln V is cheapest measured at the two ends, with one pull between them."""
    target = "beta [0 %, all velocities]: 0.02"
    out = tmp_path / "out"
    assert main(["plan", str(ENDS), "--sim", "--draws", "20", "--no-variations",
                 "--max-repeats", "8", "--target", target, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "interior" in printed
    (proposed,) = out.glob("*-proposed.yaml")
    text = proposed.read_text()
    assert "Ends-weighted repeats at 0 %" in text and "shuffled among itself" in text
    assert "per-level, ends." in text  # --allow's default names the knob
    assert main(["validate", str(proposed), "--sim"]) == 0
    rig = sim_rig_config()
    plan, prop = load_protocol(ENDS, rig=rig), load_protocol(proposed, rig=rig)
    reps = sorted((s.velocity_m_s, s.repeats) for s in design(prop))
    assert len(reps) >= 3 and reps[0][1] == reps[-1][1] > max(r for _, r in reps[1:-1])
    # the report fits the same quantities from the proposal's pulls as from the original
    model = sim_model()
    before, after = (forecast(design(p), model, draws=20, seed=0) for p in (plan, prop))
    fitted = {q.key for q in before.quantities if q.fitted == q.draws}
    assert fitted and fitted <= {q.key for q in after.quantities if q.fitted == q.draws}
    beta = after.get("beta [wire 0 %, all velocities]")
    assert beta is not None and beta.sd <= 0.02
    # and it is cheaper than the best the search finds without the knob
    plain = search(plan, model, [parse_target(target)], rig, draws=20, seed=0,
                   max_repeats=8, allowed=("repeats", "distance", "velocities", "per-level"))
    assert plain.best is not None and not any(
        c.ends_weighted for c in plain.best.variant.per_level or ())
    assert prop.estimated_s < plain.best.rig_time_s


# ---- the search against a screen's bad luck --------------------------------------------
UNLUCKY = frozenset(round(v, 9) for v in (100 * UM, 330 * UM, 1e-3))
FULL = 80


def _fake_forecast(specs, model, *, draws, seed):
    """V*'s error 5 % / sqrt(pulls), fitted from 3 velocities up; the cheapest set per
    pull (the three fastest) screened unlucky: its error 1.2 standard errors of a
    screen's sd too large in every forecast with fewer than the full draws."""
    vs = frozenset(round(s.velocity_m_s, 9) for s in specs)
    n = sum(s.repeats for s in specs)
    sd = 0.05 / math.sqrt(n) if len(vs) >= 3 else math.nan
    if vs == UNLUCKY and draws < FULL:
        sd *= 1 + 1.2 / math.sqrt(2 * (draws - 1))
    fitted = draws if math.isfinite(sd) else 0
    q = Quantity("V* [wire 0 %]", "V*", "m/s", 1e-3, sd * 1e-3, sd * 1e-3, fitted, draws,
                 "", "0 %")
    return Forecast((q,), draws, seed)


def test_an_unlucky_screen_does_not_hide_the_cheapest_set(monkeypatch):
    """The screen's few draws give the cheapest set an error 26 % too large: ranked by
    the repeats that error asks for, it came after dearer sets that met and was never
    forecast in full (the 100 % level of paper-wire: 10, 33, 100 um/s x 7)."""
    monkeypatch.setattr(search_mod, "forecast", _fake_forecast, raising=False)
    monkeypatch.setattr(variations_mod, "forecast", _fake_forecast)
    rig = sim_rig_config()
    plan = load_protocol(ENDS, rig=rig)
    target = 0.05 / math.sqrt(16.5)  # 17 pulls or more: 6 repeats of 3 velocities
    s = search(plan, None, [parse_target(f"V* [0 %]: {target * 100:.4f} %")], rig,
               draws=FULL, seed=0, max_repeats=12, allowed=("repeats", "velocities"))
    assert s.best is not None
    (choice,) = s.best.variant.per_level
    assert frozenset(round(v, 9) for v in choice.velocities) == UNLUCKY
    assert choice.repeats == 6
