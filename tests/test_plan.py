"""`rig plan`: the forecast of what a protocol buys, at the level the operator meets it
(the CLI, the files it writes, the YAML it proposes) and as the function
`rig.plan.forecast` that ensembles will be checked against. Seeds fixed, draws small."""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest

from rig.cli import main
from rig.plan import Variant, design, forecast, sim_model
from rig.plan.design import load_variant
from rig.protocol.load import load_protocol
from rig.protocol.rigload import sim_rig_config

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "protocols" / "demo.yaml"

# paper-wire's shape (a preparation per unit, 6 velocities from 1 um/s, 2 levels) with
# short pulls and preparations, so that its model and forecast take seconds.
PAPERISH = """\
protocol: paperish
rig: {rig}
steps:
  - sweep:
      over:
        vibration: [0 %, 100 %]
        velocity: [10 um/s, 33 um/s, 100 um/s, 330 um/s, 1 mm/s, 5 mm/s]
      repeats: 3
      order: shuffled
      seed: 7
      each:
        - prepare: {{vibration: 100 %, duration: 10 min}}
        - tare: {{}}
        - pull: {{intruder: wire, distance: 12 mm, return: true, settle: 2 s}}
on_fault: {{link_lost: suspend, default: abort}}
"""


@pytest.fixture(scope="module")
def model():
    return sim_model()


@pytest.fixture(scope="module")
def paperish(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plan") / "paperish.yaml"
    path.write_text(PAPERISH.format(rig=ROOT / "protocols" / "rigs" / "sim.yaml"))
    return path


def _err(fc, key: str) -> float:
    q = fc.get(key)
    assert q is not None, [x.key for x in fc.quantities]
    return q.sd


def test_plan_on_the_demo_prints_the_model_the_forecast_and_writes_table_and_figure(
        tmp_path, capsys):
    assert main(["plan", str(DEMO), "--sim", "--draws", "12", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "run scatter s        5.00 % per pull" in out  # the simulator's run_scatter
    assert "PackingParams.run_scatter" in out and "steady-window scale" in out
    assert "V* [wire 100 %]" in out and "beta [wire 0 %, all velocities]" in out
    assert "12 synthetic campaigns" in out
    for family in ("repeats", "distance", "velocities", "levels"):
        assert f"\n  {family} " in out
    rows = list(csv.DictReader((tmp_path / "plan.csv").open()))
    assert {r["family"] for r in rows} >= {"protocol", "repeats", "distance", "velocities"}
    base = [r for r in rows if r["family"] == "protocol"]
    assert abs(float(base[0]["rig_time_h"]) - 0.545) < 0.01  # rig validate's 32.7 min
    assert (tmp_path / "plan.png").stat().st_size > 10_000


def test_paper_wire_like_protocol_forecasts_every_fit_of_its_report(paperish, capsys):
    assert main(["plan", str(paperish), "--sim", "--draws", "20", "--no-variations",
                 "--out", str(paperish.parent)]) == 0
    out = capsys.readouterr().out
    for key in ("V* [wire 100 %]", "V* (V -> 0) [wire 100 %]",
                "mu_eff(V0) [wire 0 %, all velocities]", "beta_est [wire 0 %]"):
        assert key in out


def test_forecast_error_of_v_star_falls_as_one_over_sqrt_repeats(paperish, model):
    """In the linear regime (3.3 .. 100 um/s at full drive) the run scatter sets the V*
    error, which falls about as 1/sqrt(repeats). Not quite: with more repeats the
    report's linearity test cuts the regime's top velocity more often (mu(V)'s weak
    hardening tilts the line), so 2 -> 6 repeats buy 1.5x rather than sqrt(3)."""
    plan = load_protocol(paperish, rig=sim_rig_config())
    linear = (3.3e-6, 1e-5, 3.3e-5, 1e-4)
    errs = {}
    for r in (2, 4, 6):
        p = load_variant(plan, Variant(repeats=r, velocities=linear), sim_rig_config())
        errs[r] = _err(forecast(design(p), model, draws=150, seed=3), "V* [wire 100 %]")
    assert errs[2] > errs[4] > errs[6]
    assert 1.3 < errs[2] / errs[6] < 2.2, (errs, math.sqrt(3))


def test_longer_pulls_buy_almost_nothing_when_run_scatter_dominates(paperish, model):
    plan = load_protocol(paperish, rig=sim_rig_config())
    base = _err(forecast(design(plan), model, draws=100, seed=4), "V* [wire 100 %]")
    long = load_variant(plan, Variant(distance_factor=3.0), sim_rig_config())
    assert long.estimated_s > plan.estimated_s
    longer = _err(forecast(design(long), model, draws=100, seed=4), "V* [wire 100 %]")
    assert longer > 0.95 * base  # 3x the pull: within 5 % of the same error
    # ... while without run scatter the pull's own noise matters: the model says so
    quiet = sim_model_without_scatter()
    # (beta: with 0.6 % errors the 100 % curve's linearity test keeps too few velocities
    # for a V*, which the report then refuses)
    key = "beta [wire 0 %, all velocities]"
    e1 = _err(forecast(design(plan), quiet, draws=60, seed=4), key)
    e3 = _err(forecast(design(long), quiet, draws=60, seed=4), key)
    assert e3 < 0.8 * e1


def sim_model_without_scatter():
    import dataclasses

    m = sim_model()
    inner = m.pull
    return dataclasses.replace(m, run_scatter=0.0,
                               pull=lambda s: dataclasses.replace(inner(s), run_scatter=0.0))


def test_target_writes_a_protocol_that_validates_and_meets_the_target(tmp_path, capsys,
                                                                       model):
    out = tmp_path / "out"
    assert main(["plan", str(DEMO), "--sim", "--draws", "20", "--no-variations",
                 "--target", "V*: 1.5 %", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "proposal:" in text and "'V*: 1.5 %'" in text and "met" in text
    (proposed,) = out.glob("*-proposed.yaml")
    body = proposed.read_text()
    assert body.startswith("# Proposed by `rig plan")
    assert "never optimised away" in body and "preparation" in body
    assert main(["validate", str(proposed), "--sim"]) == 0
    capsys.readouterr()
    plan = load_protocol(proposed, rig=sim_rig_config())
    fc = forecast(design(plan), model, draws=20, seed=0)
    assert fc.get("V* [wire 100 %]").relative <= 0.015
    # the original protocol did not meet it (else nothing was bought)
    base = forecast(design(load_protocol(DEMO, rig=sim_rig_config())), model, draws=20)
    assert base.get("V* [wire 100 %]").relative > 0.015


def test_an_unreachable_target_says_the_best_reachable_error_and_exits_1(tmp_path, capsys):
    code = main(["plan", str(DEMO), "--sim", "--draws", "8", "--no-variations",
                 "--max-repeats", "3", "--target", "V*: 0.01 %", "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert code == 1
    assert "no allowed protocol reaches every target" in text and "NOT met" in text
    assert not list(tmp_path.glob("*.yaml"))


@pytest.mark.parametrize("target, words", [
    ("V*: two", ["'V*: two'", "'two'"]),
    ("V*: 2", ["unit", "m/s"]),
    ("viscosity: 2 %", ["unknown quantity", "'viscosity'"]),
    ("V* 2 %", ["expected 'QUANTITY: ERROR'"]),
    ("beta: -1", ["'beta: -1'"]),
])
def test_bad_targets_are_named_and_exit_2_without_a_traceback(target, words, capsys):
    assert main(["plan", str(DEMO), "--sim", "--target", target]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rig plan: --target") and "Traceback" not in err
    for w in words:
        assert w in err, err


def test_a_protocol_that_fails_validation_is_listed_with_file_and_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(DEMO.read_text().replace("duration: 2 min", "duration: 4"))
    assert main(["plan", str(bad), "--sim"]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "4 h" in err and "not a valid protocol" in err
    assert "Traceback" not in err


def test_a_target_naming_a_fit_the_protocol_does_not_have_is_exit_2(capsys):
    assert main(["plan", str(DEMO), "--sim", "--draws", "4", "--no-variations",
                 "--target", "slope: 1 %"]) == 2
    assert "the report fits no slope b" in capsys.readouterr().err


def test_from_a_run_file_of_the_simulated_rig(tmp_path):
    runs = tmp_path / "runs"
    done = subprocess.run([sys.executable, "-m", "rig.cli", "run", str(DEMO), "--sim",
                           "--out", str(runs)], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    assert done.returncode == 0, done.stderr
    (run,) = runs.glob("*.h5")
    done = subprocess.run([sys.executable, "-m", "rig.cli", "plan", str(DEMO), "--from",
                           str(run), "--draws", "20", "--no-variations", "--out",
                           str(tmp_path / "p")], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert f"run files: {run}" in out and "V* [wire 100 %]" in out
    line = next(x for x in out.splitlines() if x.startswith("  run scatter s"))
    scatter = float(line.split()[3])
    assert 1.0 < scatter < 12.0  # the simulator's 5 %, from 2 repeats at 6 points
    # a level the runs did not measure cannot be forecast from them: exit 2, named
    other = tmp_path / "levels.yaml"
    other.write_text(DEMO.read_text().replace("[0 %, 100 %]", "[0 %, 50 %, 100 %]")
                     .replace("rig: rigs/sim.yaml", f"rig: {ROOT / 'protocols/rigs/sim.yaml'}"))
    done = subprocess.run([sys.executable, "-m", "rig.cli", "plan", str(other), "--from",
                           str(run), "--no-variations"], capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert done.returncode == 2 and "vibration 50 %" in done.stderr


def test_plan_help_says_purpose_defaults_example_and_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = capsys.readouterr().out
    assert "Forecast the errors a protocol buys" in text
    assert "(default: 200)" in text and "examples:\n  rig plan" in text
    assert "exit codes:" in text and "    1  " in text and "    2  " in text
