"""A forecast error is a Monte Carlo estimate: `rig plan` states its own uncertainty
(the "MC" column, the "(± 5 %)" beside a target), and that uncertainty is the scatter
of the forecast error over the Monte Carlo's seeds, not a formula taken on trust."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.cli import main
from rig.plan import design, forecast, sim_model
from rig.plan.forecast import sd_relative_se
from rig.protocol.load import load_protocol
from rig.protocol.rigload import sim_rig_config
from tests.test_plan import DEMO


@settings(max_examples=30, deadline=None)
@given(n=st.integers(40, 400), seed=st.integers(0, 2**31 - 1))
def test_the_sd_of_normal_draws_is_uncertain_by_one_over_sqrt_2n(n, seed):
    x = np.random.default_rng(seed).standard_normal(n)
    # the sample's own fourth moment scatters; its expectation is 1 / sqrt(2 (n - 1))
    assert sd_relative_se(x) == pytest.approx(1 / math.sqrt(2 * (n - 1)), rel=0.5)


def test_heavy_tails_make_the_sd_more_uncertain_than_normal_theory_says():
    """A fit that jumps between two ranges in 5 % of the draws (V* when the linear test
    cuts a velocity): its sd is far less certain than 1 / sqrt(2 (n - 1))."""
    rng = np.random.default_rng(3)
    n, trials = 200, 400
    sds, stated = [], []
    for _ in range(trials):
        x = rng.standard_normal(n) + np.where(rng.random(n) < 0.05, 4.0, 0.0)
        sds.append(x.std(ddof=1))
        stated.append(sd_relative_se(x))
    actual = np.std(sds, ddof=1) / np.mean(sds)
    assert actual > 1.3 / math.sqrt(2 * (n - 1))  # normal theory would understate it
    assert np.mean(stated) == pytest.approx(actual, rel=0.2)
    assert sd_relative_se(np.ones(3)) != sd_relative_se(np.ones(3))  # nan below 4 draws


def test_the_stated_uncertainty_is_the_scatter_of_the_forecast_over_seeds():
    """60 forecasts of the demo, 30 draws each, seeds 0..59: the sd of V*'s forecast
    error over the seeds (itself uncertain by 9 %) against the uncertainty each forecast
    states (measured: 0.122 against 0.129). A formula off by sqrt(2) (1 / sqrt(n) for
    1 / sqrt(2 n): 0.183) fails this; the tails are the test above's."""
    plan = load_protocol(DEMO, rig=sim_rig_config())
    specs, model = design(plan), sim_model()
    errs, stated = [], []
    for seed in range(60):
        q = forecast(specs, model, draws=30, seed=seed).get("V* [wire 100 %]")
        assert q is not None and q.fitted >= 28
        errs.append(q.sd)
        stated.append(q.sd_rel_se)
    actual = float(np.std(errs, ddof=1) / np.mean(errs))
    assert 0.8 < float(np.mean(stated)) / actual < 1.25, (np.mean(stated), actual)


def test_rig_plan_prints_each_forecast_errors_own_uncertainty(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(DEMO), "--sim", "--draws", "50", "--no-variations",
                 "--target", "V*: 1.5 %", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    head = next(line for line in text.splitlines() if line.lstrip().startswith("quantity"))
    assert head.split().index("MC") > head.split().index("rel.")
    row = next(line for line in text.splitlines() if line.lstrip().startswith("V* [wire"))
    q = forecast(design(load_protocol(DEMO, rig=sim_rig_config())), sim_model(), draws=50,
                 seed=0).get("V* [wire 100 %]")
    assert q is not None and 0.05 < q.sd_rel_se < 0.15  # about 1 / sqrt(2 x 49) = 10 %
    assert f"±{q.sd_rel_se * 100:.2g}%" in row.split()
    met = next(line for line in text.splitlines() if "'V*: 1.5 %'" in line)
    assert "(± " in met and "met" in met
    (proposed,) = out.glob("*-proposed.yaml")
    assert "each error's own uncertainty from the draws" in proposed.read_text()
