"""The pull benchmark runs end to end (a short pull) and writes its figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rig.bench.pull import main


def test_a_short_pull_benchmark_reports_phases_and_physics(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    out = tmp_path / "pull.json"
    assert main(["--hours", "0.05", "--block-s", "10", "--server", "thread",
                 "--out", str(out)]) == 0
    report = json.loads(out.read_text())
    (r,) = report["results"]
    assert r["blocks"] == 18 and r["server"] == "thread"
    assert r["travel_m"] == pytest.approx(1e-5 * 180, rel=0.05)
    assert set(r["physics_s"]) == {"force", "lid", "accelerometer"}
    assert 0 < r["physics_total_s"] < r["wall_s"]
    # Force at 1612.9 S/s and lid at 100 S/s for 180 s, plus 3 accelerometer seconds.
    assert r["samples"] == pytest.approx(180 * (1612.9 + 100) + 3 * 25_600, rel=0.01)
    assert "thread" in capsys.readouterr().out


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(SystemExit):
        main(["--server", "cloud"])
