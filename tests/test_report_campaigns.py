"""rig report on simulated campaigns: the fits recover what the simulator was given.

The expected values are read from the simulator's own configuration (`SimRigConfig` of
the SIMRIG yaml passed with --sim-config, or the built-in one), never written here, and
the analysis is not told them: a campaign with another V* and another friction must give
the other V*. Short protocols (10 min preparations so the force's creep after the return
move has died out before the tare, few velocities, 3 repeats) keep the campaigns to
seconds on the simulated rig's virtual clock.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rig.cli import report as cmd
from simulators.packing.drag import DragModel
from simulators.simrig.config import SimRigConfig

SIM_RIG = Path(__file__).resolve().parent.parent / "protocols" / "rigs" / "sim.yaml"

EACH = """      each:
        - prepare: {{vibration: 100 %, duration: 10 min,
                     record: {{lid: {{stats: 10 s}}, accel: off}}}}
        - tare: {{}}
        - pull: {{intruder: {intruder}, distance: {distance}, return: true, settle: 1 s,
                 record: {{force: auto, lid: auto, accel: off}}}}
"""

WIRE = """protocol: wire-vstar
rig: {rig}
seed: 1
steps:
  - sweep:
      over: {{vibration: [100 %], velocity: [2 um/s, 5 um/s, 10 um/s]}}
      repeats: 3
      order: interleaved
""" + EACH + "on_fault: {{default: abort}}\n"

# V* halved and the local friction changed: neither is the simulator's default
OTHER_PHYSICS = {"packing": {"params": {"linear_velocity": 4.0e-4, "wire_mu0": 2.0}}}


def _run(tmp: Path, text: str, *, seed: int, sim_config: Path | None = None) -> Path:
    from rig.cli import main

    prot = tmp / "protocol.yaml"
    prot.write_text(text, encoding="utf-8")
    argv = ["run", str(prot), "--sim", "--sim-seed", str(seed), "--out", str(tmp / "runs")]
    if sim_config is not None:
        argv += ["--sim-config", str(sim_config)]
    assert main(argv) == 0
    (h5,) = sorted((tmp / "runs").glob("*.h5"))
    return h5


def _report(tmp: Path, *runs: Path) -> list[dict[str, str]]:
    out = tmp / "report"
    assert cmd.main([*(str(r) for r in runs), "--out", str(out)]) == 0
    return list(csv.DictReader((out / "fits.csv").open()))


def _fit(rows: list[dict[str, str]], parameter: str, **match: str) -> tuple[float, float]:
    (row,) = [r for r in rows if r["parameter"] == parameter
              and all(r[k] == v for k, v in match.items())]
    si = 1e-3 if row["unit"] == "mm/s" else 1.0  # fits.csv gives velocities in mm/s
    return float(row["value"]) * si, float(row["stderr"]) * si


@pytest.fixture(scope="module")
def wire_campaigns(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[list, float]]:
    """Two wire campaigns at the maximal vibration: built-in physics and other physics;
    each with its fits and the V* its simulator was configured with."""
    out = {}
    base = tmp_path_factory.mktemp("wire-default")
    run = _run(base, WIRE.format(rig=SIM_RIG, intruder="wire", distance="8 mm"), seed=1)
    out["default"] = (_report(base, run), SimRigConfig().packing.linear_velocity)
    other = tmp_path_factory.mktemp("wire-other")
    cfg = other / "simrig.yaml"
    cfg.write_text(yaml.safe_dump(OTHER_PHYSICS), encoding="utf-8")
    run = _run(other, WIRE.format(rig=SIM_RIG, intruder="wire", distance="8 mm"), seed=2,
               sim_config=cfg)
    configured = SimRigConfig.from_dict(yaml.safe_load(cfg.read_text())).packing
    out["other"] = (_report(other, run), configured.linear_velocity)
    return out


@pytest.mark.parametrize("which", ["default", "other"])
def test_fitted_vstar_is_the_configured_one(wire_campaigns: dict, which: str) -> None:
    rows, configured = wire_campaigns[which]
    v, err = _fit(rows, "V*", series="wire", vibration="100 %")
    assert 0 < err < 0.05 * v  # a real measurement, not a shrug
    assert abs(v - configured) < 3 * err, (v, err, configured)
    v0, err0 = _fit(rows, "V* (V -> 0)", series="wire")
    assert abs(v0 - configured) < 3 * err0, (v0, err0, configured)


def test_the_fit_follows_the_simulator(wire_campaigns: dict) -> None:
    (rows_a, conf_a), (rows_b, conf_b) = wire_campaigns["default"], wire_campaigns["other"]
    va, ea = _fit(rows_a, "V*", series="wire")
    vb, eb = _fit(rows_b, "V*", series="wire")
    assert conf_a != conf_b
    # the two fits are told apart by far more than their errors, in the configured ratio
    assert abs(va - vb) > 10 * math.hypot(ea, eb)
    ratio, ratio_err = va / vb, va / vb * math.hypot(ea / va, eb / vb)
    assert abs(ratio - conf_a / conf_b) < 3 * ratio_err


REPORT_DOC = Path(__file__).resolve().parent.parent / "docs" / "report.md"
README = Path(__file__).resolve().parent.parent / "README.md"


def _shown_e4(value: float, err: float) -> str:
    """A V* as docs/report.md's table writes it: (8.49 ± 0.22)e-4 m/s."""
    return f"({value * 1e4:.2f} ± {err * 1e4:.2f})e-4 m/s"


def test_docs_report_table_is_what_the_campaigns_fit(wire_campaigns: dict) -> None:
    """docs/report.md's table of these two campaigns is what they fit now (to the digits
    shown), so the figures cannot drift from the command written next to them."""
    text = REPORT_DOC.read_text(encoding="utf-8")
    for which, label in (("default", "| built-in, `--sim-seed 1` |"),
                         ("other", "`--sim-seed 2` |")):
        rows, _ = wire_campaigns[which]
        (line,) = [x for x in text.splitlines() if x.startswith("  |") and label in x]
        for parameter in ("V*", "V* (V -> 0)"):
            shown = _shown_e4(*_fit(rows, parameter, series="wire"))
            assert shown in line, f"{REPORT_DOC.name}: {label} {parameter} is now {shown}"


BEAD = """protocol: bead-sizes
rig: {rig}
seed: 1
attended: true
steps:
"""


def _bead_protocol(diameters: tuple[int, ...], velocity: str) -> str:
    text = BEAD.format(rig=SIM_RIG)
    sweeps = [("wire", "wire", "8 mm")] + [(f"bead {d} mm", f"{{bead: {d} mm}}", "10 mm")
                                          for d in diameters]
    for i, (name, intruder, distance) in enumerate(sweeps):
        if i:
            text += f'  - operator: {{message: "glue the {name}"}}\n'
        text += (f"  - sweep:\n      name: {name}\n      over: {{vibration: [100 %], "
                 f"velocity: [{velocity}]}}\n      repeats: 3\n      order: sequential\n")
        text += EACH.format(intruder=intruder, distance=distance)
    return text + "on_fault: {default: abort}\n"


def test_bead_force_linear_in_d_and_mu_like_one_over_d(tmp_path: Path) -> None:
    diameters = (2, 3, 4, 6)
    run = _run(tmp_path, _bead_protocol(diameters, "33 um/s"), seed=4)
    rows = _report(tmp_path, run)
    slope, slope_err = _fit(rows, "slope b", series="bead", vibration="100 %")
    (lin,) = [r for r in rows if r["parameter"] == "slope b"]
    assert "linear (quadratic term not significant" in lin["note"]
    # the simulator's F_b(D) at this point: a line, whose slope the fit must recover
    params = SimRigConfig().packing
    model = DragModel(params)
    d = np.array(diameters) * 1e-3
    points = list(csv.DictReader((tmp_path / "report" / "points.csv").open()))
    v = 1e-3 * float(next(p["velocity_mm_s"] for p in points if p["intruder"] == "bead"))
    fb = [model.steady(v, params.accel_rms_max, bead_diameter=x).bead for x in d]
    expected_slope = float(np.polyfit(d, fb, 1)[0])
    assert abs(slope - expected_slope) < 3 * slope_err, (slope, slope_err, expected_slope)
    p, p_err = _fit(rows, "exponent p", series="bead")
    assert abs(p + 1) < max(3 * p_err, 0.05), (p, p_err)
    assert p_err < 0.2
    # the figures docs/report.md and the README quote for this campaign are these
    for doc in (REPORT_DOC, README):
        text = " ".join(doc.read_text(encoding="utf-8").split())
        for shown in (f"{slope:.2f} ± {slope_err:.2f} N/m", f"{expected_slope:.2f}",
                      f"p = {p:.3f} ± {p_err:.3f}"):
            assert shown in text, f"{doc.name}: the bead campaign now gives {shown}"


def test_error_scale() -> None:
    from scipy import stats

    from rig.report.weighting import error_scale

    t68 = stats.t.ppf(stats.norm.cdf(1.0), [2, 6, 8])
    # no pool (one repeat per point): the residuals alone, Student t with the fit's dof
    scale0, dof0, note0 = error_scale(5.0, 2, 0)
    assert dof0 == 2 and "residuals alone" in note0
    assert scale0 == pytest.approx((5.0 / 2) ** 0.5 * t68[0])
    assert np.isnan(error_scale(5.0, 0, 0).factor)  # neither: the error is unknown, not small
    scale, dof, _ = error_scale(2.0, 2, 6)  # residuals as expected: only the t quantile
    assert dof == 8
    assert scale == pytest.approx(t68[2])
    # residuals somewhat beyond the pool (lack of fit p = 0.13): they widen it
    wide = error_scale(6.0, 2, 6)
    assert wide.factor == pytest.approx((12.0 / 8) ** 0.5 * t68[2]) and wide.dof == 8
    # far beyond (p = 0.0022): widened as much, and the note says the model misfits
    misfit = error_scale(40.0, 2, 6)
    assert misfit.factor == pytest.approx((46.0 / 8) ** 0.5 * t68[2]) and misfit.dof == 8
    assert "misfits" in misfit.note and "lack of fit p = 0.0022" in misfit.note
    assert "misfits" not in wide.note
