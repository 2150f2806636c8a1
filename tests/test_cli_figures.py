"""The commands a user meets: ``rig`` and ``python -m simulators.stickslip``."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from rig import cli
from simulators.stickslip.__main__ import main as stickslip_main


def _rows(path):
    with path.open() as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    assert cli.main(["demo", "--out", str(out)]) == 0
    return out


def test_demo_writes_figure4_tables_and_plots(demo_dir):
    for name in ("figure4a.png", "figure4b.png", "compaction.png", "frequency_response.png",
                 "wire_mu_eff.png", "bead_mu_eff.png", "force_signal.png"):
        data = (demo_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    rows = _rows(demo_dir / "figure4a.csv")
    assert len(rows) == 6 * 40
    for row in rows:
        assert 0.0 <= float(row["mean_force"]) <= 1.0
        assert float(row["error"]) <= 1e-6 * float(row["mean_force"]) + 1e-12
    # The paper's shape: at the smallest velocity the weak drives sit near their
    # threshold and the strong ones near zero; at the largest all slide.
    by = {(float(r["gamma"]), float(r["velocity"])): float(r["mean_force"]) for r in rows}
    vmin, vmax = min(v for _, v in by), max(v for _, v in by)
    assert by[(0.28, vmin)] > 0.72 and by[(7.0, vmin)] < 0.01
    assert all(by[(g, vmax)] == 1.0 for g in (0.28, 0.4, 0.7, 1.4, 2.8, 7.0))


def test_figure4b_collapses_on_one_minus_gamma_except_the_resonance(demo_dir):
    rows = _rows(demo_dir / "figure4b.csv")
    assert len(rows) == 3 * 40
    for row in rows:
        omega, gamma, value = float(row["omega"]), float(row["gamma"]), float(row["threshold"])
        if math.isnan(value):
            assert omega == 1.0 and gamma > 4 / math.pi and row["regime"] == "unbounded"
            continue
        assert abs(value - max(1.0 - gamma, 0.0)) <= 3 * float(row["error"]) + 1e-9


def test_mean_force_command_prints_value_and_regime(capsys):
    assert stickslip_main(["mean-force", "0.1", "7", "10"]) == 0
    out = capsys.readouterr().out
    assert "regime=slipping" in out and "<F> = 0.0927207" in out


def test_bad_parameter_is_an_error_naming_it(capsys):
    assert stickslip_main(["mean-force", "0.1", "-7", "10"]) == 2
    assert "gamma must be >= 0" in capsys.readouterr().err


def test_rig_version_from_the_installed_console_script():
    done = subprocess.run([sys.executable, "-m", "rig.cli", "--version"],
                          capture_output=True, text=True, check=True)
    assert done.stdout.startswith("sonorig ")
