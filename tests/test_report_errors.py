"""`rig report` answers every failure with one `rig: <what> <where> <what to do>` line and
its exit code, never with a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_report_runs import make_run

from rig.cli import report as cmd
from rig.errors import EXIT_ENVIRONMENT, EXIT_INTERNAL, EXIT_INVALID


def test_a_missing_run_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cmd.main([str(tmp_path / "gone.h5")]) == EXIT_INVALID
    err = capsys.readouterr().err
    assert err.startswith(f"rig: {tmp_path / 'gone.h5'}: no such file; give the path of a "
                          "run file (.h5)")
    assert "Traceback" not in err


def test_a_report_that_cannot_be_written(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    run = make_run(tmp_path / "r.h5", means={"u0000-a": 2e-4}, seed=1)
    blocked = tmp_path / "a-file"
    blocked.write_text("not a directory")
    assert cmd.main([str(run), "--out", str(blocked)]) == EXIT_ENVIRONMENT
    err = capsys.readouterr().err
    assert err.startswith("rig: cannot write the report in ") and "choose another --out" in err


def test_a_bug_is_named_with_its_place_not_a_traceback(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    run = make_run(tmp_path / "r.h5", means={"u0000-a": 2e-4}, seed=1)

    def broken(*_a: object) -> None:
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr("rig.report.tables.points", broken)
    assert cmd.main([str(run), "--out", str(tmp_path / "rep")]) == EXIT_INTERNAL
    err = capsys.readouterr().err
    assert err.startswith("rig: internal error in rig report (ZeroDivisionError: float "
                          "division by zero) at ") and "test_report_errors.py:" in err
