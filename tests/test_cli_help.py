"""Every verb explains itself: purpose, defaults, an example, exit codes; `rig resume`
(a run file) and `rig continue` (the daemon's queue) no longer share a name; `rig run`
keeps RUN.log beside the run file."""

from __future__ import annotations

import subprocess
import sys

import pytest

from rig.cli import main

VERBS = ["demo", "validate", "run", "resume", "report", "daemon", "submit", "status",
         "queue", "pause", "continue", "abort", "cancel", "confirm", "clear", "logs", "sim"]


def help_of(capsys, *args: str) -> str:
    with pytest.raises(SystemExit) as done:
        main([*args, "--help"])
    assert done.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("verb", VERBS)
def test_each_verb_says_its_purpose_an_example_and_its_exit_codes(capsys, verb):
    text = help_of(capsys, verb)
    usage, _, rest = text.partition("\n\n")
    assert usage.startswith(f"usage: rig {verb}")
    purpose = rest.splitlines()[0]
    assert purpose[0].isupper() and purpose.endswith("."), purpose
    assert "\nexamples:\n  rig " in text
    assert "\nexit codes:\n" in text and "    0  done" in text and "70  a bug" in text
    assert "``" not in text  # no reST markup shown to a person


def test_defaults_are_shown_once(capsys):
    text = help_of(capsys, "run")
    assert "run directory (default: runs)" in text
    assert "(default: 0)" in text  # --sim-seed: a zero default is still a default
    assert "(default: None)" not in text and "default: False" not in text


def test_the_top_level_help_points_at_the_verbs(capsys):
    text = help_of(capsys)
    assert "rig VERB --help" in text and "continue" in text and "``" not in text


def test_a_bare_resume_names_the_run_file_and_points_at_continue(capsys):
    assert main(["resume"]) == 2
    err = capsys.readouterr().err
    assert "rig resume RUN.h5" in err and "rig continue" in err


def test_run_keeps_a_log_of_its_terminal_lines_beside_the_run_file(tmp_path):
    done = subprocess.run([sys.executable, "-m", "rig.cli", "run", "demo", "--sim",
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    (log,) = tmp_path.glob("*.log")
    (run_file,) = tmp_path.glob("*.h5")
    assert log.stem == run_file.stem
    header, *lines = log.read_text().splitlines()
    assert header.startswith("--- rig run ")
    assert lines == (done.stdout + done.stderr).splitlines()
    assert any("attempt 1: done" in line for line in lines)
