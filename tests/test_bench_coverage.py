"""The coverage benchmark's table (`python -m rig.bench coverage`), from an ensemble
summary: one line per quantity and physics with a truth, velocities in mm/s."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from rig.bench import coverage


def test_the_table_reads_the_ensembles_summaries(tmp_path: Path, capsys):
    (tmp_path / "wire").mkdir()
    fields = ["variant", "fit", "series", "vibration", "parameter", "unit", "n", "truth",
              "truth_kind", "bias", "sd", "sd_over_stderr", "coverage", "coverage_err",
              "coverage_estimand", "estimand"]
    rows = [["physics-a", "linear mu = V / V*", "wire", "100 %", "V*", "m/s", "40", "5e-4",
             "model", "-1e-6", "1e-5", "1.05", "0.675", "0.074", "0.7", "4.9e-4"],
            ["physics-a", "log mu = mu_eff(V0) + beta ln(V/V0), all velocities", "wire",
             "0 %", "mu_eff(V0)", "", "40", "", "", "", "0.01", "", "", "", "", ""]]
    with (tmp_path / "wire" / "ensemble.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(fields)
        w.writerows(rows)
    assert coverage.main(["--out", str(tmp_path), "--table-only"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 3  # header, rule, V* (mu_eff(V0) has no truth)
    assert out[2] == ("| V* [wire 100 %] | a | 40 | 0.5 mm/s (model) | -2.0% | -0.10 | "
                      "1.05 | 68% ± 7% | 70% |")


def test_seeds_campaigns_and_physics_reach_the_ensembles_command():
    import pytest

    args = coverage.command("bead", 80, Path("/o"), 2, True, 200, ("physics-default",))
    assert args[:3] == ["sim", "ensemble", "--refit"]
    assert args[args.index("--seed0") + 1] == "200" and args[args.index("-n") + 1] == "80"
    assert [a for a in args if a.endswith(".yaml")][1:] == [
        str(coverage.PROTOCOLS / "physics-default.yaml")]
    assert coverage._campaigns("wire=80, vanishing=24") == {"wire": 80, "bead": 30,
                                                            "vanishing": 24}
    for bad in ("wires=3", "wire=0", "wire=x"):
        with pytest.raises(SystemExit, match="NAME=N"):
            coverage._campaigns(bad)
    with pytest.raises(SystemExit, match=r"no .*nowhere\.yaml"):
        coverage.main(["--physics", "nowhere", "--table-only"])


def test_the_table_names_a_quantity_as_rig_plan_does():
    from rig.bench.coverage import row_label
    from rig.plan.forecast import quantity_key
    from rig.report.tables import FitRow

    for fit, series, vib, v in (("linear mu = V / V*", "wire", "100 %", math.nan),
                                ("log mu = mu_eff(V0) + beta ln(V/V0), all velocities",
                                 "wire", "0 %", math.nan),
                                ("F_b = a + b D", "bead", "0 %", 3.3e-5)):
        row = FitRow(fit, series, vib, v, "x", 1.0, 0.1, "", 3, 1.0, 0.5, "")
        csv_row = {"fit": fit, "series": series, "vibration": vib, "parameter": "x",
                   "velocity_m_s": "" if math.isnan(v) else repr(v)}
        assert row_label(csv_row) == quantity_key(row)
    assert quantity_key(row) == "x [bead 0 %, V = 3.3e-05 m/s]"
