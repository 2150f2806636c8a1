"""`rig validate`: the printed plan and the exit codes, through argparse."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest
from labrig import filled_lab_path

from rig.cli import validate as validate_cmd
from rig.protocol import load_protocol

ROOT = Path(__file__).resolve().parents[1]


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="rig")
    sub = parser.add_subparsers(dest="command", required=True)
    validate_cmd.add_parser(sub)
    args = parser.parse_args(argv)
    assert args.func is validate_cmd.run
    return validate_cmd.run(args)


def test_valid_protocol_prints_the_plan(capsys):
    path = ROOT / "protocols" / "demo.yaml"
    assert _run(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    plan = load_protocol(path)
    assert "protocol   demo" in out
    assert re.search(r"^units\s+14$", out, re.M)
    for unit in plan.units:  # the table: one row per unit, in execution order
        assert re.search(rf"^\s*{unit.index}\s+{unit.id}\s+\d+:\d\d:\d\d\s+", out, re.M)
    rows = [line.split()[1] for line in out.splitlines() if re.match(r"^\s*\d+\s+u\d{4}", line)]
    assert rows == [u.id for u in plan.units]
    hours = float(re.search(r"estimated duration\s+([\d.]+) h", out).group(1))
    assert hours == pytest.approx(plan.estimated_s / 3600, abs=1e-3)
    mb = float(re.search(r"expected data\s+([\d.]+) MB", out).group(1))
    assert mb == pytest.approx(plan.estimated_bytes / 1e6, abs=0.05)
    assert "warning: " in out and "endpoints" in out  # no simulator running
    assert out.rstrip().endswith("valid")


def test_rig_option_overrides_the_protocols_rig(capsys):
    lab = filled_lab_path()  # the template, filled in
    assert _run(["validate", str(ROOT / "protocols" / "demo.yaml"), "--rig", str(lab)]) == 0
    out = capsys.readouterr().out
    assert f"rig        {lab}" in out and "warning" not in out


def test_invalid_protocol_prints_every_problem_and_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("protocol: bad\nsteps:\n  - prepare: {vibration: 120 %, duration: 1 h}\n"
                   "  - pull: {vibration: 0 %, velocity: 9 mm/s, distance: 1 mm}\n")
    assert _run(["validate", str(bad)]) == 2
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{bad}:3 steps[0].prepare.vibration: ")
    assert lines[1].startswith(f"{bad}:4 steps[1].pull.velocity: ")
    assert lines[-1] == f"invalid: {bad} (2 problems)"


def test_invalid_rig_option_exits_2(tmp_path, capsys):
    assert _run(["validate", str(ROOT / "protocols" / "demo.yaml"),
                 "--rig", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().out


def test_missing_protocol_exits_2(tmp_path, capsys):
    assert _run(["validate", str(tmp_path / "none.yaml")]) == 2
    assert "cannot read" in capsys.readouterr().out
