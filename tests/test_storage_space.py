"""Free space before a run: refuse below 1.2 x the plan's estimate, warn below 3 x, with
the margin in the message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rig.storage import check_space, space
from rig.storage.space import REFUSE_BELOW, WARN_BELOW

GB = 1e9


@pytest.mark.parametrize(("free", "verdict", "said"), [
    (1.0 * GB, "refuse", "margin 0.50x, below the 1.2x a run needs. Free at least 1.4 GB"),
    (2.3 * GB, "refuse", "margin 1.15x"),
    (2.5 * GB, "warn", "margin 1.25x, below 3x; the run may stop on a full disk"),
    (6.5 * GB, "ok", "margin 3.25x"),
])
def test_verdicts_and_margins(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, free: float,
                              verdict: str, said: str) -> None:
    monkeypatch.setattr(space, "free_bytes", lambda _p: int(free))
    monkeypatch.setattr(space, "size_limit", lambda: None)
    got = check_space(tmp_path, 2 * GB)
    assert got.verdict == verdict, got.message
    assert said in got.message and "the plan writes up to 2 GB" in got.message
    assert str(tmp_path) in got.message
    assert got.margin == pytest.approx(free / (2 * GB))


def test_thresholds_are_the_documented_ones() -> None:
    assert (REFUSE_BELOW, WARN_BELOW) == (1.2, 3.0)


def test_an_out_dir_not_made_yet_is_judged_by_its_parent(tmp_path: Path) -> None:
    got = check_space(tmp_path / "runs" / "new", 1000.0)
    assert got.verdict == "ok" and got.free_bytes and got.free_bytes > 1000


def test_a_file_size_limit_counts_like_free_space(tmp_path: Path) -> None:
    # a child with `ulimit -f` of 1 MB: a 10 MB plan is refused there
    code = ("import resource, sys\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (1_000_000, resource.RLIM_INFINITY))\n"
            "from rig.storage import check_space\n"
            "c = check_space(sys.argv[1], 10e6)\n"
            "print(c.verdict, c.message)\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert out.startswith("refuse ") and "ulimit -f" in out, out


def test_unknown_free_space_warns(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(space, "free_bytes", lambda _p: None)
    monkeypatch.setattr(space, "size_limit", lambda: None)
    got = check_space(tmp_path, 5e6)
    assert got.verdict == "warn" and "cannot be read" in got.message
