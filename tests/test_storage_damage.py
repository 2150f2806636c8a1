"""Damaged run files and journals answer in seconds: what could be read, with the damage
named, or DamagedFile / exit 2; never a hang, a crash or a traceback.

The files are made through the RunFile API (`make_run` of the report tests: pulls of a
known force), then cut short (``truncate``: an interrupted copy, a full disk), left by a
writer killed with SIGKILL and then cut short, or overwritten in the middle. Every read
of a damaged file runs in a child process with a deadline: a hang (HDF5's SWMR retry
loop, the failure of issue 10) fails the test instead of stalling the suite.
"""

from __future__ import annotations

import csv
import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from test_report_runs import make_run

from rig.errors import DamagedFile, StorageError
from rig.storage import Journal, JournalDamaged, RunFile, RunMeta, file_state, open_run
from rig.storage.reader import readable_length
from rig.storage.schema import PULL_FORCE, attempt_path

ROOT = Path(__file__).resolve().parents[1]
DEADLINE_S = 30.0  # far above the seconds a damaged file takes; far below "forever"
MEANS = {f"u{i:04d}-p": 2e-4 * (1 + 0.02 * i) for i in range(6)}


def env() -> dict[str, str]:
    e = dict(os.environ)
    paths = (str(ROOT), str(ROOT / "tests"), e.get("PYTHONPATH"))
    e["PYTHONPATH"] = os.pathsep.join(p for p in paths if p)
    return e


READ = """
import json, sys, time
from rig.report.runs import ReportError, load_campaign
for path in sys.argv[1:]:
    t = time.monotonic()
    try:
        c = load_campaign([path])
        out = {"pulls": len(c.pulls), "damage": c.runs[0].damage,
               "gaps": [g.what for g in c.gaps]}
    except ReportError as exc:
        out = {"error": str(exc)}
    out["seconds"] = time.monotonic() - t
    print(json.dumps(out), flush=True)
"""


def read_in_child(*paths: Path) -> list[dict]:
    """load_campaign on each file, in a child killed past the deadline."""
    try:
        res = subprocess.run([sys.executable, "-c", READ, *map(str, paths)], env=env(),
                             capture_output=True, text=True, timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading {[p.name for p in paths]} hung past {DEADLINE_S:g} s")
    assert res.returncode == 0, res.stderr[-2000:]
    return [json.loads(ln) for ln in res.stdout.splitlines()]


def report_cli(path: Path, out: Path) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run([sys.executable, "-m", "rig.report", str(path), "--out",
                               str(out)], env=env(), capture_output=True, text=True,
                              timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"rig report {path.name} hung past {DEADLINE_S:g} s")


def cut(src: Path, dst: Path, fraction: float) -> Path:
    shutil.copyfile(src, dst)
    os.truncate(dst, int(src.stat().st_size * fraction))
    return dst


@pytest.fixture(scope="module")
def closed_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_run(tmp_path_factory.mktemp("closed") / "r.h5", means=MEANS, seed=2)


KILLED = """
import os, signal, sys
from pathlib import Path
import numpy as np
from rig.storage import RunFile
from rig.storage.schema import PULL_FORCE
from test_report_runs import make_run
path = make_run(Path(sys.argv[1]), means=MEANS, seed=2)
run = RunFile.reopen(path)  # a resumed session, killed in the middle of a long pull
u = run.unit("u0099-i", {"velocity_m_s": 1e-5, "vibration": "100 %"})
force = u.channel(PULL_FORCE, "N", rate_hz=20.0, t0_s=0.0)
rng = np.random.default_rng(0)
for _ in range(40):
    force.append(2e-4 + 1e-5 * rng.standard_normal(5000))
    run.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run whose writer was killed (SIGKILL) during a long pull after six done ones."""
    path = tmp_path_factory.mktemp("killed") / "k.h5"
    code = KILLED.replace("MEANS", repr(MEANS))
    res = subprocess.run([sys.executable, "-c", code, str(path)], env=env(),
                         capture_output=True, text=True, timeout=DEADLINE_S)
    assert res.returncode == -9, res.stderr[-2000:]
    return path


def test_truncated_copies_of_a_closed_run_are_damaged_files_in_seconds(
        closed_run: Path, tmp_path: Path) -> None:
    cuts = [cut(closed_run, tmp_path / f"t{int(f * 100)}.h5", f) for f in (0.1, 0.5, 0.9)]
    for path, got in zip(cuts, read_in_child(*cuts), strict=True):
        assert got["seconds"] < 5, got  # it used to hang forever
        assert "truncated" in got["error"] and path.name in got["error"], got
    with pytest.raises(DamagedFile, match=r"t50\.h5: damaged, truncated: .* bytes on disk"):
        with open_run(cuts[1]):
            pass
    res = report_cli(cuts[1], tmp_path / "rep")
    assert res.returncode == 2
    assert res.stderr.startswith("rig: ") and "t50.h5" in res.stderr
    assert "truncated" in res.stderr and "Use a copy made before the damage" in res.stderr
    assert "Traceback" not in res.stderr


def test_a_killed_then_truncated_run_reports_what_it_holds(killed_run: Path,
                                                           tmp_path: Path) -> None:
    cuts = [cut(killed_run, tmp_path / f"k{int(f * 100)}.h5", f) for f in (0.5, 0.9, 0.99)]
    whole, *cut_reads = read_in_child(killed_run, *cuts)
    assert whole["pulls"] == len(MEANS) and not whole["damage"]
    assert whole["gaps"] == ["running"]  # the pull it was killed in
    for got in cut_reads:
        assert got["seconds"] < 5, got
        assert got["damage"].startswith("truncated:"), got
        # the six pulls before the cut are analysed; the one it cut is a gap saying so
        assert got["pulls"] == len(MEANS), got
        assert len(got["gaps"]) == 1 and got["gaps"][0].startswith("damaged"), got
    assert f"{PULL_FORCE}: " in cut_reads[-1]["gaps"][0]  # n of m samples left
    state = file_state(cuts[1])
    assert state.writer == "swmr" and state.missing_bytes > 0


def test_bytes_overwritten_in_the_middle_are_named_not_a_traceback(closed_run: Path,
                                                                    tmp_path: Path) -> None:
    bad = tmp_path / "overwritten.h5"
    data = bytearray(closed_run.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 65536] = random.Random(0).randbytes(65536)
    bad.write_bytes(bytes(data))
    res = report_cli(bad, tmp_path / "rep")
    assert res.returncode in (0, 2), res.stderr[-2000:]
    assert "Traceback" not in res.stderr and "internal error" not in res.stderr
    if res.returncode == 0:  # reported as far as it could be read, the damage named
        assert "is damaged" in res.stderr
        rows = list(csv.DictReader((tmp_path / "rep" / "units.csv").open()))
        assert any("damaged" in " ".join(r.values()) for r in rows)
    else:
        assert res.stderr.startswith("rig: ") and "damaged" in res.stderr


def test_damage_sweep_every_reader_answers(closed_run: Path, killed_run: Path,
                                           tmp_path: Path) -> None:
    # 4 KiB of garbage at 12 places of each file, and cuts at 12 lengths: each read
    # ends (pulls, gaps naming the damage, or an error naming it) within the deadline
    rng = random.Random(20261217)
    files: list[Path] = []
    for src in (closed_run, killed_run):
        size = src.stat().st_size
        for k in range(6):
            q = tmp_path / f"{src.stem}-o{k}.h5"
            data = bytearray(src.read_bytes())
            at = rng.randrange(0, size - 4096)
            data[at:at + 4096] = rng.randbytes(4096)
            q.write_bytes(bytes(data))
            files.append(q)
            files.append(cut(src, tmp_path / f"{src.stem}-t{k}.h5", rng.uniform(0.02, 0.99)))
    got = read_in_child(*files)
    assert len(got) == len(files)
    for path, g in zip(files, got, strict=True):
        assert g["seconds"] < 10, (path.name, g)
        if "error" in g:
            assert path.name in g["error"] and ("damaged" in g["error"]
                                                or "not an HDF5" in g["error"]), g


def test_open_run_on_files_that_are_not_run_files(tmp_path: Path) -> None:
    with pytest.raises(StorageError, match="no such run file"):
        with open_run(tmp_path / "nope.h5"):
            pass
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\0" * 5000)
    with pytest.raises(DamagedFile, match="not an HDF5 file"):
        with open_run(junk):
            pass
    short = tmp_path / "short.h5"
    short.write_bytes(b"\x89HDF\r\n\x1a\n\x02\x08")  # a superblock cut after 10 bytes
    with pytest.raises(DamagedFile):
        with open_run(short):
            pass


def test_readable_length_stops_at_the_first_chunk_cut_off(tmp_path: Path) -> None:
    p = tmp_path / "r.h5"
    run = RunFile.create(p, RunMeta(run_id="r", protocol_name="r", protocol_text=""))
    u = run.unit("u", {})
    ch = u.channel("x", "N", rate_hz=100.0, t0_s=0.0)  # 1024-sample chunks
    ch.append(np.random.default_rng(0).random(10_000))
    u.end("done", {})
    run.close("done", "", {})
    with h5py.File(p, "r") as f:
        ds = f[attempt_path("u", 1)]["x"]
        assert readable_length(ds, p.stat().st_size) == 10_000
        ends = []
        ds.id.chunk_iter(lambda info: ends.append((info.chunk_offset[0],
                                                   info.byte_offset + info.size)))
        k, end = sorted(ends)[4]
        assert readable_length(ds, end - 1) <= k  # the fifth chunk is cut: 4 whole ones


# ---- the journal ------------------------------------------------------------------------
def test_a_garbled_journal_line_names_file_and_line(tmp_path: Path) -> None:
    j = Journal(tmp_path / "r.journal.jsonl")
    j.append({"event": "run_started", "run_id": "r"})
    j.append({"event": "unit_done", "unit": "u1"})
    with open(j.path, "ab") as fh:
        fh.write(b'{"event": "unit_done", "unit": \x00\x00 garbled\n')
    j.append({"event": "unit_done", "unit": "u2"})
    with pytest.raises(JournalDamaged, match=rf"{j.path}:3: garbled journal line") as info:
        j.done()
    assert isinstance(info.value, DamagedFile) and isinstance(info.value, ValueError)
    assert "Repair or remove the line" in str(info.value)


def test_a_garbled_last_line_is_skipped_and_cut_when_reopened(tmp_path: Path) -> None:
    j = Journal(tmp_path / "r.journal.jsonl")
    j.append({"event": "unit_done", "unit": "u1"})
    with open(j.path, "ab") as fh:
        fh.write(b"\x00\x00\x00\n")  # a crash mid-write, with a newline after it
    assert j.done() == {"u1"}
    j2 = Journal(j.path)  # opening again cuts it, so the next record is not after it
    j2.append({"event": "unit_done", "unit": "u2"})
    assert Journal(j.path).done() == {"u1", "u2"}
    with open(j.path, "ab") as fh:
        fh.write(b'{"event":"unit_done","unit":"u3"}')  # whole, only its newline lost
    Journal(j.path).append({"event": "unit_done", "unit": "u4"})
    assert Journal(j.path).done() == {"u1", "u2", "u3", "u4"}


def test_a_journal_is_matched_to_its_run_file(tmp_path: Path) -> None:
    a = RunFile.create(tmp_path / "a.h5", RunMeta(run_id="a", protocol_name="p",
                                                  protocol_text=""))
    a.close("done", "", {})
    b = RunFile.create(tmp_path / "b.h5", RunMeta(run_id="b", protocol_name="p",
                                                  protocol_text=""))
    b.close("done", "", {})
    ja = Journal(tmp_path / "a.journal.jsonl")
    ja.append({"event": "run_started", "run_id": "a", "run_file": "a.h5"})
    assert ja.check_run(tmp_path / "a.h5") == "a"
    with pytest.raises(JournalDamaged, match=r"journal of another run: it belongs to run "
                                             r"'a', .*b\.h5 is run 'b'"):
        ja.check_run(tmp_path / "b.h5")
    # a journal written before run_id was recorded: its run_file names the run
    old = Journal(tmp_path / "old.journal.jsonl")
    old.append({"event": "run_started", "run_file": "b.h5"})
    assert old.check_run(tmp_path / "b.h5") == "b"
    empty = Journal(tmp_path / "empty.journal.jsonl")
    empty.append({"event": "unit_done", "unit": "u"})
    with pytest.raises(JournalDamaged, match="names no run"):
        empty.check_run(tmp_path / "a.h5")
