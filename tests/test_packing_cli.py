"""The packing CLI (summary, figures) and its benchmark entry point."""

from __future__ import annotations

import json

import pytest

from simulators.bench import packing as bench
from simulators.packing import DragModel, PackingParams, approximate_mean_force
from simulators.packing.__main__ import main
from simulators.packing.plots import write_figures
from simulators.packing.summary import summarize


def test_summary_reports_the_papers_numbers():
    s = summarize(drag=DragModel(PackingParams()))
    assert s.phi_prepared == pytest.approx(0.6, abs=0.005)
    assert s.accel_rms_max_g == pytest.approx(0.35)
    assert s.accel_peak_frequency == pytest.approx(400.0, abs=5.0)
    assert s.v_star_model == pytest.approx(s.v_star_configured, rel=2e-3)
    assert all(a > b for a, b in zip(s.wire_mu_still, s.wire_mu_max, strict=True)
               if a != b)
    assert s.bead2_mu_still[2] == pytest.approx(6.0, rel=0.03)


def test_cli_prints_the_summary(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "0.350 g" in out and "V* configured" in out and "bead D = 2 mm" in out
    assert len([line for line in out.splitlines() if "e-0" in line]) >= 6


def test_figures_are_written(tmp_path):
    paths = write_figures(tmp_path, DragModel(PackingParams(), approximate_mean_force))
    names = {p.name for p in paths}
    assert {"compaction.png", "frequency_response.png", "wire_mu_eff.png",
            "bead_mu_eff.png"} <= names
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_benchmark_runs_and_writes_json(tmp_path, monkeypatch):
    monkeypatch.setattr(bench, "_pin_one_core", lambda: "not pinned (test)")
    out = tmp_path / "bench.json"
    rc = bench.main(["--repeats", "1", "--out", str(out)])
    res = json.loads(out.read_text())
    assert rc == (0 if res["goal_met"] else 1)
    assert res["rows"]["force"]["samples"] == 3_600_000
    assert res["rows"]["lid"]["samples"] == 36_000
    assert res["rows"]["accel"]["samples"] == 1_536_000
    assert res["total_best"] > 0
