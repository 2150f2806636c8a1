"""The simulator's truth of the report's quantities (rig.ensemble.truth) against the
model itself, with changed physics; the summary's statistics on known numbers."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from rig.ensemble.summary import coverage, summarize
from rig.ensemble.truth import TruthModel, closed_form
from rig.report.tables import FitRow, Point
from simulators.packing.drag import DragModel
from simulators.simrig.config import PiezoDrive, SimRigConfig
from simulators.stickslip import threshold


def _model(**params: float) -> TruthModel:
    sim = SimRigConfig()
    if params:
        sim = replace(sim, packing=sim.packing.replace(**params))
    return TruthModel(sim, max_drive_vpp=5.0, frequency_hz=400.0)


def test_v_star_at_full_drive_is_the_configured_one_and_grows_below():
    m = _model(linear_velocity=6e-4, gamma_max=2.0)
    assert m.gamma(1.0) == pytest.approx(2.0)
    assert m.v_star(1.0) == pytest.approx(6e-4, rel=1e-6)
    # less vibration: a smaller sliding amplitude, a steeper low-V slope, a smaller V*
    assert m.v_star(0.75) < 6e-4 * 0.75
    assert math.isnan(m.v_star(0.5))  # gamma = 1: no linear regime
    # the low-V slope, checked on the model's own mean at a small V
    v = 1e-7
    assert m.wire_mu(v, 0.75) / v == pytest.approx(1 / m.v_star(0.75), rel=2e-3)


def test_the_threshold_vanishes_where_gamma_is_one():
    w = SimRigConfig().packing.omega_ref
    for g in (0.3, 0.8, 0.97):  # the spring-block threshold is 1 - gamma below gamma = 1
        assert threshold(g, w) == pytest.approx(1 - g, abs=1e-6)
    assert abs(threshold(1.02, w)) < 1e-6
    assert _model().vanishing_level() == pytest.approx(1 / 3)
    assert _model(gamma_max=1.95).vanishing_level() == pytest.approx(0.5128, rel=1e-3)
    # the amplifier's gain is in the mapping from drive fraction to gamma
    sim = replace(SimRigConfig(), drive=PiezoDrive(amplifier_gain=16.0))
    m = TruthModel(sim, 5.0, 400.0)
    assert m.gamma(1.0) == pytest.approx(3.0 * 0.8)
    assert m.vanishing_level() == pytest.approx(1 / 2.4)


def _pt(series: str, vib: str, level: float, v: float, d: float = 0.0) -> Point:
    nan = math.nan
    return Point(series, "bead" if d else "wire", d, vib, level, v, 3, 0, nan, nan, nan,
                 nan, nan, nan, nan, nan, nan, nan, nan, "")


def _row(parameter: str, series: str = "wire", vib: str = "0 %", v: float = math.nan
         ) -> FitRow:
    return FitRow("f", series, vib, v, parameter, 0.0, 0.0, "", 3, math.nan, math.nan, "")


def test_closed_forms_without_vibration_against_the_model():
    m = _model(wire_beta=0.1)
    pts = [_pt("wire", "0 %", 0.0, v) for v in (1e-4, 1e-3)]
    assert closed_form(_row("beta"), m, pts)[0] == 0.1
    assert closed_form(_row("mu_eff(V0)"), m, pts) is None  # the report's mu0: no closed form
    vib = [_pt("wire", "100 %", 1.0, 1e-4)]
    assert closed_form(_row("beta", vib="100 %"), m, vib) is None
    # the bead's F_b slope against D: the model's F_b at two diameters
    beads = [_pt("bead 2 mm", "0 %", 0.0, 1e-3, 2e-3), _pt("bead 4 mm", "0 %", 0.0, 1e-3, 4e-3)]
    b, _ = closed_form(_row("slope b", "bead", "0 %", 1e-3), m, beads)
    drag = DragModel(m.params)
    fb = [drag.steady(1e-3, 0.0, bead_diameter=d, depth=m.sim.depth_m).bead
          for d in (2e-3, 4e-3)]
    assert b == pytest.approx((fb[1] - fb[0]) / 2e-3, rel=1e-9)
    assert closed_form(_row("exponent p", "bead", "0 %", 1e-3), m, beads)[0] == -1.0


def test_coverage_and_the_summary_on_known_numbers():
    c, err = coverage(np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.5, 0.5, 1.0, 0.1]), 2.0)
    assert c == 0.75 and err == pytest.approx(math.sqrt(0.75 * 0.25 / 4))
    assert coverage(np.array([5.0, 6.0]), np.array([1.0, 1.0]), 0.0)[1] == pytest.approx(
        math.sqrt(0.6827 * 0.3173 / 2))
    fits = [{"fit": "f", "series": "wire", "vibration": "", "velocity_m_s": None,
             "parameter": "x", "value": v, "stderr": 1.0, "unit": "", "truth": 0.0,
             "truth_kind": "model", "estimand": 0.5} for v in (-2.0, 0.5, 1.0, None)]
    results = [{"variant": "a", "index": i, "status": "done", "fits": [f]}
               for i, f in enumerate(fits)]
    results.append({"variant": "a", "index": 9, "status": "failed"})
    (row,) = summarize(results)
    assert (row.n, row.n_missing) == (3, 1)
    assert row.mean == pytest.approx(-0.5 / 3) and row.bias == pytest.approx(-0.5 / 3)
    assert row.coverage == pytest.approx(2 / 3)
    assert row.pull_sd == pytest.approx(np.std([-2.0, 0.5, 1.0], ddof=1))
    assert row.coverage_estimand == pytest.approx(2 / 3)  # |0.5-0.5|, |1-0.5| <= 1
