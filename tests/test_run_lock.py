"""One writer per run, with two real processes: a second writer is refused with the
holder named, a dead holder's lock is free, and two runs started in the same second get
two names. (Two `rig resume` of one run at once both wrote it and corrupted the file.)

The processes are this file run as a script: ``hold`` takes the lock (of RunLock, of
RunFile.reopen, or of a new name) and keeps it until its stdin closes; ``try`` attempts
once and prints what happened.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

import h5py
import pytest

from rig.errors import EXIT_ENVIRONMENT, ConfigError, RunLocked
from rig.storage import RunFile, RunLock, RunMeta, lock_path, reserve_run_paths
from rig.storage.schema import Entry

ROOT = Path(__file__).resolve().parents[1]
NOW = "2026-12-13T15:34:36+00:00"


def child(mode: str, what: str, path: str) -> int:
    try:
        if what == "lock":
            held: object = RunLock.acquire(path)
        elif what == "runfile":
            held = RunFile.reopen(path)
        else:  # "reserve": path is the out dir
            held = reserve_run_paths(path, "demo", now=datetime.fromisoformat(NOW))
            print(json.dumps({"run_file": str(held.run_file)}), flush=True)  # type: ignore[attr-defined]
    except RunLocked as exc:
        print(json.dumps({"locked": str(exc)}), flush=True)
        return EXIT_ENVIRONMENT
    print(json.dumps({"held": os.getpid()}), flush=True)
    if mode == "hold":
        sys.stdin.read()  # until the parent closes it
    if isinstance(held, RunLock):
        held.release()
    return 0


def spawn(mode: str, what: str, path: Path) -> subprocess.Popen[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, __file__, mode, what, str(path)], env=env,
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def first_line(proc: subprocess.Popen[str]) -> dict:
    assert proc.stdout is not None
    line = proc.stdout.readline()  # bounded: the child prints at once or exits
    assert line, f"the child said nothing (exit {proc.wait(timeout=30)})"
    return json.loads(line)


def attempt(what: str, path: Path) -> tuple[int, dict]:
    proc = spawn("try", what, path)
    out = first_line(proc)
    proc.stdin.close()  # type: ignore[union-attr]
    return proc.wait(timeout=30), out


def stop(proc: subprocess.Popen[str]) -> None:
    if proc.stdin and not proc.stdin.closed:
        proc.stdin.close()
    proc.wait(timeout=30)


def test_a_second_writer_is_refused_with_the_holder_named(tmp_path: Path) -> None:
    run = tmp_path / "demo-20261213-153436.h5"
    holder = spawn("hold", "lock", run)
    try:
        assert first_line(holder) == {"held": holder.pid}
        rc, out = attempt("lock", run)
        assert rc == EXIT_ENVIRONMENT
        msg = out["locked"]
        assert f"{run}: another process writes this run" in msg
        assert f"pid {holder.pid} on {socket.gethostname()}" in msg
        assert "test_run_lock.py hold lock" in msg and "since 20" in msg
        assert "Wait for it to end, or stop it" in msg
    finally:
        stop(holder)
    rc, out = attempt("lock", run)  # released: free again
    assert rc == 0 and "held" in out
    assert not lock_path(run).exists()  # a released lock leaves no file behind


def test_a_dead_holders_lock_is_free(tmp_path: Path) -> None:
    run = tmp_path / "r.h5"
    holder = spawn("hold", "lock", run)
    try:
        first_line(holder)
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait(timeout=30)
    finally:
        stop(holder)
    assert lock_path(run).exists()  # its file stays, naming a dead process ...
    with RunLock.acquire(run) as lock:  # ... but the kernel released its flock
        assert lock.held
        info = json.loads(lock_path(run).read_text())
        assert info["pid"] == os.getpid()


def test_two_resumes_of_one_run_one_is_refused_before_writing(tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    RunFile.create(path, RunMeta(run_id="r", protocol_name="p", protocol_text="")).close(
        "interrupted", "", {})
    first = spawn("hold", "runfile", path)
    try:
        assert "held" in first_line(first)
        size = path.stat().st_size
        rc, out = attempt("runfile", path)
        assert rc == EXIT_ENVIRONMENT and "another process writes this run" in out["locked"]
        assert path.stat().st_size == size  # the second wrote nothing
    finally:
        stop(first)
    with h5py.File(path, "r") as f:  # the first closed nothing: it was only holding
        assert f[Entry.PATH].attrs[Entry.RESUMES] == 1


def test_two_runs_started_in_the_same_second_get_two_names(tmp_path: Path) -> None:
    a, b = spawn("hold", "reserve", tmp_path), spawn("hold", "reserve", tmp_path)
    try:
        names = {first_line(a)["run_file"], first_line(b)["run_file"]}
        assert names == {str(tmp_path / "demo-20261213-153436.h5"),
                         str(tmp_path / "demo-20261213-153436-2.h5")}
    finally:
        stop(a)
        stop(b)


def test_reserved_names_skip_runs_that_exist_and_refuse_unsafe_names(tmp_path: Path) -> None:
    now = datetime.fromisoformat(NOW).astimezone(UTC)
    (tmp_path / "demo-20261213-153436.h5").write_bytes(b"")  # an earlier run of that name
    with reserve_run_paths(tmp_path, "demo", now=now) as lock:
        assert lock.run_file.name == "demo-20261213-153436-2.h5"
        assert lock.journal.name == "demo-20261213-153436-2.journal.jsonl"
        with reserve_run_paths(tmp_path, "demo", now=now) as other:
            assert other.run_file.name == "demo-20261213-153436-3.h5"
    for bad in ("../x", "a/b", "..", "x\ny", ""):
        with pytest.raises(ConfigError, match="cannot name a run file"):
            reserve_run_paths(tmp_path, bad)


if __name__ == "__main__":
    sys.exit(child(*sys.argv[1:4]))


def test_a_dead_writer_is_told_from_a_live_one(tmp_path):
    import json
    import socket
    import subprocess
    import sys

    from rig.storage.lock import lock_path, writer_alive

    run_file = tmp_path / "r.h5"
    assert writer_alive(run_file) is False  # no lock: nobody writes
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    for pid, host, alive in ((os.getpid(), socket.gethostname(), True),
                             (int(gone.stdout), socket.gethostname(), False),
                             (os.getpid(), "another-host", None)):
        lock_path(run_file).write_text(json.dumps({"pid": pid, "host": host}))
        assert writer_alive(run_file) is alive, (pid, host)
