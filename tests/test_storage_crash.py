"""kill -9 of a writing process at random moments leaves every flushed sample readable,
and RunFile.reopen continues the same file; a reader follows a file being written.

The writer is this file run as a script in a child process. It writes units of two
channels and a table whose values are a known function of their index, and after each
flush appends to a progress file how much of each unit it has flushed. The parent kills
it with SIGKILL, then checks the HDF5 file against the last progress line.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.storage import RunFile, RunMeta
from rig.storage.schema import Channel, Entry, Events, Units, attempt_path
from rig.storage.superblock import clear_status, status_flags

FORCE_HZ, LID_HZ = 1000.0, 100.0


def force_values(unit: int, start: int, n: int) -> np.ndarray:
    return unit * 1e6 + np.arange(start, start + n, dtype="f8")


def lid_values(unit: int, start: int, n: int) -> np.ndarray:
    return -(unit * 1e6 + np.arange(start, start + n, dtype="f8"))


def unit_id(rnd: int, k: int) -> str:
    return f"r{rnd}-u{k:04d}"


def child(path: str, progress: str, rnd: int, seed: int, n_units: int, mode: str) -> None:
    """Write units until killed (or n_units, then close cleanly)."""
    rng = random.Random(seed)
    if rnd == 0:
        meta = RunMeta(run_id="crash", protocol_name="crash", protocol_text="steps: []\n")
        run = RunFile.create(path, meta)
    else:
        run = RunFile.reopen(path)
    prog = open(progress, "a")  # kept open until the process dies
    done: dict[str, dict[str, int]] = {}
    for k in range(n_units):
        code = rnd * 1000 + k
        u = run.unit(unit_id(rnd, k), {"k": k, "round": rnd})
        f = u.channel("force", "N", rate_hz=FORCE_HZ, t0_s=0.0)
        lid = u.channel("lid", "m", rate_hz=LID_HZ, t0_s=0.0)
        tab = u.table("stats", {"t": "s", "mean": "N"})
        if mode == "die_in_structure" and k == 2:
            os.kill(os.getpid(), signal.SIGKILL)  # inside a structure window, not SWMR
        nf = nl = nr = 0
        live = mode == "live"  # one endless unit, paced, flushed at every block
        for _ in range(10**9 if live else rng.randint(2, 12)):
            if live:
                time.sleep(0.002)
            m = rng.randint(1, 3000)
            f.append(force_values(code, nf, m))
            nf += m
            ml = rng.randint(0, 300)
            lid.append(lid_values(code, nl, ml))
            nl += ml
            tab.append(t=float(nr), mean=float(code))
            nr += 1
            if live or rng.random() < 0.6:
                run.flush()
                done[unit_id(rnd, k)] = {"code": code, "force": nf, "lid": nl, "rows": nr}
                prog.write(json.dumps(done) + "\n")
                prog.flush()
        u.end("done", {"n": nf})
        run.event("unit", "done", t_s=float(k), unit_id=unit_id(rnd, k))
    run.close("done", "all units written", {"units": n_units})
    prog.write(json.dumps(done) + "\nCLOSED\n")
    prog.flush()


def last_progress(progress: Path) -> dict[str, dict[str, int]]:
    lines = [ln for ln in progress.read_text().splitlines() if ln.startswith("{")]
    out: dict[str, dict[str, int]] = {}
    for ln in lines:
        try:
            out = json.loads(ln)
        except ValueError:  # a line torn by the kill
            pass
    return out


def run_child(path: Path, progress: Path, rnd: int, seed: int, n_units: int,
              mode: str = "") -> subprocess.Popen:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[1])  # the repo, however rig is installed
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, __file__, str(path), str(progress), str(rnd),
                             str(seed), str(n_units), mode], env=env)


def wait_for_flush(proc: subprocess.Popen, progress: Path) -> None:
    deadline = time.monotonic() + 60
    while not last_progress(progress):
        assert proc.poll() is None, "the writer died before its first flush"
        assert time.monotonic() < deadline, "the writer never flushed"
        time.sleep(0.01)


def check(h5: h5py.File, flushed: dict[str, dict[str, int]]) -> None:
    """Every sample the child reported flushed is there, equal to what was written."""
    for f in h5[Events.PATH].values():
        f[:]  # the whole event log reads back
    for uid, p in flushed.items():
        g = h5[attempt_path(uid, 1)]
        code = p["code"]
        f, lid = g["force"], g["lid"]
        assert f.shape[0] >= p["force"] and lid.shape[0] >= p["lid"]
        np.testing.assert_array_equal(f[: p["force"]], force_values(code, 0, p["force"]))
        np.testing.assert_array_equal(lid[: p["lid"]], lid_values(code, 0, p["lid"]))
        assert g["stats/t"].shape[0] >= p["rows"]
        np.testing.assert_array_equal(g["stats/mean"][: p["rows"]], float(code))
        assert f.attrs[Channel.UNITS] == "N" and f.attrs[Channel.RATE_HZ] == FORCE_HZ


def read_crashed(path: Path, tmp: Path) -> h5py.File:
    """Open a crashed file as a reader would: SWMR read when the flag says SWMR, and in
    any case a copy repaired by clear_status opens with plain h5py."""
    flags = status_flags(path)
    if flags == 0:  # killed between the clean close and the reopen of a structure window
        return h5py.File(path, "r", locking=False)
    if flags & 0x4:
        with h5py.File(path, "r", swmr=True, locking=False) as h5:
            assert Units.PATH in h5
    copy = tmp / f"copy-{time.monotonic_ns()}.h5"
    shutil.copy(path, copy)
    assert clear_status(copy)
    return h5py.File(copy, "r", locking=False)


@pytest.mark.slow
def test_kill9_at_random_moments_then_reopen(tmp_path: Path) -> None:
    path = tmp_path / "run.h5"
    rng = random.Random(20261213)
    all_flushed: dict[str, dict[str, int]] = {}
    rounds = [""] * 4 + ["die_in_structure", ""]
    for rnd, mode in enumerate(rounds):
        progress = tmp_path / f"progress{rnd}.txt"
        progress.touch()
        proc = run_child(path, progress, rnd, seed=rng.randrange(1 << 30), n_units=10_000,
                         mode=mode)
        if mode:
            proc.wait(timeout=60)
        else:
            wait_for_flush(proc, progress)
            time.sleep(rng.uniform(0.0, 0.6))
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=60)
        assert proc.returncode == -signal.SIGKILL
        flushed = last_progress(progress)
        if not mode:
            assert flushed, "the child never reported a flush"
        else:
            assert len(flushed) == 2  # units 0 and 1 flushed, killed creating unit 2
        all_flushed.update(flushed)
        with read_crashed(path, tmp_path) as h5:
            check(h5, all_flushed)  # this round's and every earlier round's samples
    # the last reopen writes a few units and closes cleanly
    progress = tmp_path / "progress-final.txt"
    proc = run_child(path, progress, len(rounds), seed=1, n_units=3)
    assert proc.wait(timeout=60) == 0
    assert progress.read_text().rstrip().endswith("CLOSED")
    all_flushed.update(last_progress(progress))
    assert status_flags(path) == 0
    with h5py.File(path, "r") as h5:
        check(h5, all_flushed)
        assert h5[Entry.PATH].attrs[Entry.STATUS] == "done"
        assert h5[Entry.PATH].attrs[Entry.RESUMES] == len(rounds)
        kinds = [k.decode() for k in h5[Events.at(Events.KIND_FIELD)][:]]
        assert kinds.count("resume") == len(rounds)
        units = [u.decode() for u in h5[Events.at(Events.UNIT_ID)][:]]
        # every unit the child finished before its last flush has its event
        assert {u for u, k in zip(units, kinds, strict=True) if k == "unit"} >= {
            uid for uid in all_flushed if uid.startswith(f"r{len(rounds)}-")}


def test_reader_sees_data_grow_while_written(tmp_path: Path) -> None:
    path = tmp_path / "live.h5"
    progress = tmp_path / "progress.txt"
    progress.touch()
    proc = run_child(path, progress, 0, seed=7, n_units=1, mode="live")
    try:
        wait_for_flush(proc, progress)
        deadline = time.monotonic() + 30
        # one reader, opened while the writer appends, refreshing the same dataset
        with h5py.File(path, "r", swmr=True, locking=False) as h5:
            ds = h5[attempt_path("r0-u0000", 1)]["force"]
            seen: list[int] = []
            while len(set(seen)) < 5 and time.monotonic() < deadline:
                ds.refresh()
                n = ds.shape[0]
                np.testing.assert_array_equal(ds[:n], force_values(0, 0, n))
                seen.append(n)
                time.sleep(0.02)
        assert len(set(seen)) >= 5, f"the reader saw no growth: {seen}"
        assert seen == sorted(seen)
        assert proc.poll() is None  # the writer was never disturbed by the reader
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)


if __name__ == "__main__":
    a = sys.argv[1:]
    child(a[0], a[1], int(a[2]), int(a[3]), int(a[4]), a[5] if len(a) > 5 else "")
