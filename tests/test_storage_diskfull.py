"""A full disk while a run is written: DiskFull, a clean exit, the file readable up to its
last flush, and reopened and continued once there is room again.

The writer is this file run as a script in a child process (like the crash test): it
writes units of two channels and a table of known values through the RunFile API and a
journal line per flush, and records what it flushed in a progress file kept outside the
limited file system. The room runs out either under a file-size limit
(``RLIMIT_FSIZE`` with SIGXFSZ ignored: EFBIG) or, where unprivileged user namespaces
allow it, on a small tmpfs of its own (a real ENOSPC). With ``reserve=0`` the writer
meets the failing write itself (the path that crashed with SIGSEGV); with its reserve it
stops before the disk is full and closes the file cleanly with its status.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from rig.errors import EXIT_ENVIRONMENT, DiskFull
from rig.storage import Journal, RunFile, RunMeta, diskfull, open_run
from rig.storage.schema import Entry, attempt_path

FORCE_HZ, LID_HZ = 1000.0, 100.0
ROOT = Path(__file__).resolve().parents[1]


def force_values(unit: int, start: int, n: int) -> np.ndarray:
    # noise-like, so that deflate does not hide the growth of the file
    noise = np.random.default_rng(unit).random(start + n)[start:]
    return unit * 1e6 + np.arange(start, start + n) + noise


def lid_values(unit: int, start: int, n: int) -> np.ndarray:
    return -(unit * 1e6 + np.arange(start, start + n, dtype="f8"))


def child(path: str, progress: str, mode: str, limit: int, reserve: int,
          n_units: int) -> int:
    """Write units until the room runs out (or n_units); exit 3 on DiskFull."""
    if mode == "fsize":
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    journal = Journal(Path(path).with_suffix(".journal.jsonl"))
    prog = open(progress, "a")  # outside the limited file system
    first = not Path(path).exists()
    try:
        if first:
            run = RunFile.create(path, RunMeta(run_id="full", protocol_name="full",
                                               protocol_text="steps: []\n"),
                                 reserve_bytes=reserve)
        else:
            run = RunFile.reopen(path, reserve_bytes=reserve)
        base = 0 if first else 100
        for k in range(base, base + n_units):
            u = run.unit(f"u{k:03d}", {"k": k})
            f = u.channel("force", "N", rate_hz=FORCE_HZ, t0_s=0.0)
            lid = u.channel("lid", "m", rate_hz=LID_HZ, t0_s=0.0)
            tab = u.table("stats", {"t": "s", "mean": "N"})
            nf = nl = nr = 0
            for _ in range(6):
                f.append(force_values(k, nf, 3000))
                nf += 3000
                lid.append(lid_values(k, nl, 300))
                nl += 300
                tab.append(t=float(nr), mean=float(k))
                nr += 1
                run.flush()
                journal.append({"event": "flushed", "unit": f"u{k:03d}", "force": nf})
                prog.write(json.dumps({"unit": f"u{k:03d}", "code": k, "force": nf,
                                       "lid": nl, "rows": nr}) + "\n")
                prog.flush()
            u.end("done", {"n": nf})
        run.close("done", "all units written", {"done": n_units})
        prog.write("CLOSED\n")
        return 0
    except DiskFull as exc:
        print(f"DISKFULL {exc}", file=sys.stderr, flush=True)
        run_or_none = locals().get("run")
        if run_or_none is not None:  # what an engine does on its way out
            try:
                run_or_none.close("interrupted", f"disk full: {exc}", {})
            except DiskFull as again:  # the file was abandoned: nothing recorded
                assert str(again) == str(exc) and run_or_none.failure is not None
        prog.write(f"DISKFULL {json.dumps(str(exc))}\n")
        prog.flush()
        return EXIT_ENVIRONMENT


def flushed(progress: Path) -> dict[str, dict[str, int]]:
    out: dict[str, dict[str, int]] = {}
    for ln in progress.read_text().splitlines():
        if ln.startswith("{"):
            rec = json.loads(ln)
            out[rec["unit"]] = rec
    return out


def check(h5: h5py.File, units: dict[str, dict[str, int]]) -> None:
    """Every sample reported flushed is in the file, equal to what was written."""
    for uid, p in units.items():
        g = h5[attempt_path(uid, 1)]
        assert g["force"].shape[0] >= p["force"] and g["lid"].shape[0] >= p["lid"]
        np.testing.assert_array_equal(g["force"][: p["force"]],
                                      force_values(p["code"], 0, p["force"]))
        np.testing.assert_array_equal(g["lid"][: p["lid"]],
                                      lid_values(p["code"], 0, p["lid"]))
        np.testing.assert_array_equal(g["stats/mean"][: p["rows"]], float(p["code"]))


def child_cmd(path: Path, progress: Path, mode: str, limit: int, reserve: int,
              n_units: int) -> list[str]:
    return [sys.executable, __file__, str(path), str(progress), mode, str(limit),
            str(reserve), str(n_units)]


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def run_child(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, env=child_env(), capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("reserve", [0, 300_000], ids=["failed-write", "reserve"])
@pytest.mark.parametrize("limit", [700_000, 1_900_000])
def test_file_size_limit_ends_in_diskfull_then_reopen(tmp_path: Path, reserve: int,
                                                      limit: int) -> None:
    path, progress = tmp_path / "full.h5", tmp_path / "progress.txt"
    res = run_child(child_cmd(path, progress, "fsize", limit, reserve, 50))
    assert res.returncode == EXIT_ENVIRONMENT, res.stderr[-3000:]  # no signal, no crash
    assert "DISKFULL" in res.stderr and "Free space, then `rig resume" in res.stderr
    assert "Segmentation" not in res.stderr and "Traceback" not in res.stderr
    units = flushed(progress)
    assert units  # it wrote a while before the limit
    with open_run(path) as h5:
        check(h5, units)
        status = h5[Entry.PATH].attrs[Entry.STATUS]
    # with a reserve the file was closed cleanly, saying why; after a failed write it
    # was abandoned as it was (like a kill -9)
    assert status == ("interrupted" if reserve else "running")
    # the limit is gone (this process has none): continue the same file
    run = RunFile.reopen(path)
    u = run.unit("u900", {"k": 900})
    u.channel("force", "N", rate_hz=FORCE_HZ, t0_s=0.0).append(force_values(900, 0, 5000))
    u.end("done", {})
    run.close("done", "resumed after freeing space", {"done": 1})
    with open_run(path) as h5:
        check(h5, units)
        np.testing.assert_array_equal(h5[attempt_path("u900", 1)]["force"][:],
                                      force_values(900, 0, 5000))
        assert h5[Entry.PATH].attrs[Entry.STATUS] == "done"
        assert h5[Entry.PATH].attrs[Entry.RESUMES] == 1


def _userns_tmpfs() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                            "mount -t tmpfs -o size=1m tmpfs /mnt 2>/dev/null || "
                            "mount -t tmpfs -o size=1m tmpfs /tmp"],
                           capture_output=True, timeout=30)
    return probe.returncode == 0


@pytest.mark.skipif(not _userns_tmpfs(), reason="no unprivileged user namespace to mount "
                    "a small tmpfs in")
@pytest.mark.parametrize("reserve", [0, 300_000], ids=["failed-write", "reserve"])
def test_real_enospc_on_a_small_tmpfs_then_free_space_and_resume(tmp_path: Path,
                                                                  reserve: int) -> None:
    # In a mount namespace of its own: a 1.5 MB tmpfs, the writer fills it, the script
    # copies the file out, deletes a filler file (frees space), and a second writer
    # continues the same file in it.
    mnt, out = tmp_path / "mnt", tmp_path / "out"
    mnt.mkdir()
    out.mkdir()
    run_path = mnt / "full.h5"
    p1, p2 = tmp_path / "progress1.txt", tmp_path / "progress2.txt"
    first = " ".join(child_cmd(run_path, p1, "tmpfs", 0, reserve, 50))
    second = " ".join(child_cmd(run_path, p2, "tmpfs", 0, 0, 1))
    script = (f"mount -t tmpfs -o size=1500k tmpfs {mnt} && "
              f"head -c 400000 /dev/zero > {mnt}/filler && "
              f"{first}; echo $? > {out}/rc1; cp {run_path} {out}/at-full.h5; "
              f"cp {mnt}/full.journal.jsonl {out}/; rm {mnt}/filler; "
              f"{second}; echo $? > {out}/rc2; cp {run_path} {out}/resumed.h5")
    res = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c",
                          script], env=child_env(), capture_output=True, text=True,
                         timeout=180)
    assert (out / "rc1").read_text().strip() == str(EXIT_ENVIRONMENT), res.stderr[-3000:]
    assert "No space" not in res.stderr.split("DISKFULL")[0]  # no raw HDF5 error first
    assert "Segmentation" not in res.stderr and "Traceback" not in res.stderr
    assert ("no space left on the device" if not reserve else "refused") in res.stderr
    units = flushed(p1)
    assert len(units) >= 2
    with open_run(out / "at-full.h5") as h5:
        check(h5, units)
    # the journal's lines are whole: none torn by the full disk
    recs = Journal(out / "full.journal.jsonl").records()
    assert recs and all(r["event"] == "flushed" for r in recs)
    assert (out / "rc2").read_text().strip() == "0", res.stderr[-3000:]
    units2 = flushed(p2)
    with open_run(out / "resumed.h5") as h5:
        check(h5, units)
        check(h5, units2)
        assert h5[Entry.PATH].attrs[Entry.STATUS] == "done"


def test_journal_append_on_a_full_device_is_diskfull_and_leaves_no_torn_line(
        tmp_path: Path) -> None:
    j = Journal(tmp_path / "run.journal.jsonl")
    j.append({"event": "run_started", "run_id": "r"})
    before = j.path.read_bytes()
    real_write = os.write

    def full(fd: int, data: bytes) -> int:  # the device takes half a line, then ENOSPC
        if len(data) > 10 and not getattr(full, "done", False):
            full.done = True  # type: ignore[attr-defined]
            real_write(fd, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    mp = pytest.MonkeyPatch()
    mp.setattr(os, "write", full)
    try:
        with pytest.raises(DiskFull, match=r"journal.*Free space, then `rig resume"):
            j.append({"event": "unit_done", "unit": "u1"})
    finally:
        mp.undo()
    assert j.path.read_bytes() == before  # the half line was taken back
    j.append({"event": "unit_done", "unit": "u2"})
    assert Journal(j.path).done() == {"u2"}


def test_dev_full_is_a_real_enospc_for_the_journal() -> None:
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    j = Journal.__new__(Journal)
    j.path = Path("/dev/full")
    with pytest.raises(DiskFull, match="no space left"):
        j.append({"event": "x"})


def test_errno_is_read_from_hdf5_messages() -> None:
    exc = RuntimeError("Unable to synchronously flush file (file write failed: time = x, "
                       "filename = 'a.h5', file descriptor = 3, errno = 28, error message "
                       "= 'No space left on device', buf = 0x1, total write size = 9)")
    assert diskfull.errno_of(exc) == errno.ENOSPC and diskfull.is_disk_full(exc)
    assert diskfull.is_disk_full(OSError(errno.EDQUOT, "quota"))
    assert not diskfull.is_write_failure(KeyError("x"))
    assert diskfull.human(1_500_000_000) == "1.5 GB" and diskfull.human(12) == "12 B"


if __name__ == "__main__":
    a = sys.argv[1:]
    sys.exit(child(a[0], a[1], a[2], int(a[3]), int(a[4]), int(a[5])))


def test_below_the_reserve_samples_in_hand_are_stored_and_the_next_read_refused(
        tmp_path: Path) -> None:
    # The run file is into its reserve (a reserve larger than any disk): a new unit and
    # a flush are refused, and so is the engine's next read (`refuse_if_full`), but a
    # channel made for a block already read, its samples, the unit's end and the close
    # still go in, so that nothing read is lost.
    path = tmp_path / "reserve.h5"
    run = RunFile.create(path, RunMeta(run_id="r", protocol_name="r",
                                       protocol_text="steps: []\n"))
    u = run.unit("u000", {"k": 0})
    run.reserve_bytes = 10**18
    with pytest.raises(DiskFull, match="reading the next block refused"):
        u.refuse_if_full("reading the next block")
    with pytest.raises(DiskFull, match="structure refused"):
        run.unit("u001", {"k": 1})
    with pytest.raises(DiskFull, match="flushing samples refused"):
        run.flush()
    block = force_values(0, 0, 1234)
    ch = u.channel("force", "N", rate_hz=FORCE_HZ, t0_s=0.0)
    ch.append(block)
    u.table("stats", {"mean": "N"}).append(mean=1.5)
    u.end("failed: disk_full", {"n": len(block)})
    run.close("faulted", "disk full", {})
    with open_run(path) as h5:
        g = h5[attempt_path("u000", 1)]
        np.testing.assert_array_equal(g["force"][:], block)
        assert g["stats/mean"][:].tolist() == [1.5]
        assert h5[Entry.PATH].attrs[Entry.STATUS] == "faulted"
        assert "u001" not in h5["entry/units"]
