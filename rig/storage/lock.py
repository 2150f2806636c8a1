"""One writer per run: a lock beside the run file, and new run names that never collide.

`RunLock` is an exclusive ``flock`` on ``RUN.lock`` beside ``RUN.h5``, taken without
waiting and held by the writer (``rig run``, ``rig resume``, the daemon) for its whole
session. A second writer gets `RunLocked` naming the holder (pid, host, command line,
since when), read from the lock file, where the holder wrote them. The kernel releases
a flock when its holder dies, however it dies, so a dead holder's lock is simply free:
no stale lock to clean up by hand. (HDF5's own file locking is off in the writer so
that SWMR readers never block it; it would not name the holder either.)

`reserve_run_paths` picks a new run name in an out dir, ``<protocol>-<date>-<time>``,
``-2``, ``-3`` ... by creating its lock file with O_EXCL: of two processes started in
the same second, each gets its own name.

A released lock's file is removed (by its holder, still holding it: a process that
opened the old file then sees that it locked a removed file and tries again).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import socket
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from types import TracebackType

from rig.errors import ConfigError, RunLocked, StorageError
from rig.storage.journal import journal_path

LOCK_SUFFIX = ".lock"
#: names that end up in file names: no separators, no "..", no control characters
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,100}$")
#: how many names "-2", "-3" ... are tried in one second before giving up
MAX_SUFFIX = 1000


def lock_path(run_file: str | os.PathLike[str]) -> Path:
    """The lock of a run file: ``RUN.h5`` -> ``RUN.lock``."""
    p = Path(run_file)
    return p.with_name(p.stem + LOCK_SUFFIX)


class RunLock:
    """The exclusive right to write one run (its run file and journal)."""

    def __init__(self, run_file: str | os.PathLike[str]) -> None:
        self.run_file = Path(run_file)
        self.journal = journal_path(self.run_file)
        self.path = lock_path(self.run_file)
        self._fd: int | None = None

    @classmethod
    def acquire(cls, run_file: str | os.PathLike[str]) -> RunLock:
        """Take the lock of ``run_file`` now, or raise RunLocked naming its holder."""
        lock = cls(run_file)
        lock._take(exclusive_create=False)
        return lock

    @property
    def held(self) -> bool:
        return self._fd is not None

    def _take(self, *, exclusive_create: bool) -> None:
        flags = os.O_RDWR | os.O_CREAT | (os.O_EXCL if exclusive_create else 0)
        while True:
            try:
                fd = os.open(self.path, flags | getattr(os, "O_CLOEXEC", 0), 0o644)
            except FileExistsError:
                raise
            except OSError as exc:
                raise StorageError(f"{self.path}: cannot create the run's lock file "
                                   f"({exc.strerror}): check that {self.path.parent} "
                                   "exists and is writable") from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                raise RunLocked(f"{self.run_file}: another process writes this run: "
                                f"{holder}. Wait for it to end, or stop it, then try "
                                "again") from None
            except OSError as exc:
                os.close(fd)
                raise StorageError(f"{self.path}: cannot lock the run ({exc.strerror})"
                                   ) from exc
            if _same_file(fd, self.path):
                break
            os.close(fd)  # locked a lock file its holder removed meanwhile: again
            flags &= ~os.O_EXCL
        self._fd = fd
        self._write_holder()

    def _write_holder(self) -> None:
        assert self._fd is not None
        info = {"pid": os.getpid(), "host": socket.gethostname(),
                "command": " ".join(_masked(sys.argv)) or sys.executable,
                "since": datetime.now(UTC).isoformat(timespec="seconds"),
                "run_file": str(self.run_file)}
        data = (json.dumps(info, sort_keys=True) + "\n").encode()
        with contextlib.suppress(OSError):  # a full disk must not cost the lock itself
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, data, 0)

    def release(self) -> None:
        """Give the run up (idempotent). The lock file is removed while still held."""
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            if _same_file(self._fd, self.path):
                self.path.unlink()
        os.close(self._fd)  # closing releases the flock
        self._fd = None

    def __enter__(self) -> RunLock:
        if self._fd is None:
            self._take(exclusive_create=False)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.release()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            if self._fd is not None:
                os.close(self._fd)

    def __repr__(self) -> str:
        return f"RunLock({str(self.run_file)!r}, held={self.held})"


def _holder_info(run_file: str | os.PathLike[str]) -> dict[str, object] | None:
    """What the lock file of ``run_file`` says of its holder; None when unreadable.
    Raises FileNotFoundError when there is no lock file."""
    try:
        info = json.loads(lock_path(run_file).read_bytes() or b"{}")
    except FileNotFoundError:
        raise
    except (OSError, ValueError):
        return None
    return info if isinstance(info, dict) else None


def holder_is_this_process(run_file: str | os.PathLike[str]) -> bool:
    """True if the lock of ``run_file`` names this process as its holder."""
    try:
        info = _holder_info(run_file)
    except FileNotFoundError:
        return False
    return (info is not None and info.get("pid") == os.getpid()
            and info.get("host") == socket.gethostname())


def writer_alive(run_file: str | os.PathLike[str]) -> bool | None:
    """Is a process writing ``run_file`` now? False when no lock names a writer or the
    writer it names (on this host) is gone, as after ``kill -9`` or a power cut; None
    when the writer is on another host (cannot tell from here). Reads the lock file
    only: taking the lock to ask would refuse a writer starting at that moment."""
    try:
        info = _holder_info(run_file)
    except FileNotFoundError:
        return False
    pid = info.get("pid") if info is not None else None
    if info is None or not isinstance(pid, int) or info.get("host") != socket.gethostname():
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # alive, another user's
    return True


def _same_file(fd: int, path: Path) -> bool:
    try:
        a, b = os.fstat(fd), os.stat(path)
    except OSError:
        return False
    return (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)


def _read_holder(fd: int) -> str:
    """The holder as its lock file names it."""
    try:
        raw = os.pread(fd, 4096, 0)
        info = json.loads(raw) if raw.strip() else {}
    except (OSError, ValueError):
        info = {}
    if not isinstance(info, dict) or "pid" not in info:
        return "a process that has not written its name yet (it has just started)"
    return (f"pid {info.get('pid')} on {info.get('host', '?')} "
            f"({info.get('command', '?')}) since {info.get('since', '?')}")


def check_name(name: str) -> str:
    """``name`` if it can be part of a file name: letters, digits, ``. _ + -``."""
    if not _SAFE_NAME.match(name) or ".." in name:
        raise ConfigError(f"protocol name {name!r} cannot name a run file: use letters, "
                          "digits and . _ + - only (no /, no .., at most 100 characters)")
    return name


def reserve_run_paths(out_dir: str | os.PathLike[str], protocol_name: str, *,
                      now: datetime | None = None) -> RunLock:
    """A new run's name in ``out_dir``, reserved and locked for this process: the held
    `RunLock`, whose ``run_file`` and ``journal`` are the paths to write. Raises
    ConfigError for a protocol name that cannot be a file name, StorageError when the
    out dir cannot be created or written."""
    check_name(protocol_name)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise StorageError(f"{out}: cannot create the run directory ({exc.strerror}): "
                           "choose another --out, or make it writable") from exc
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%d-%H%M%S")
    for k in range(1, MAX_SUFFIX + 1):
        stem = f"{protocol_name}-{stamp}" + (f"-{k}" if k > 1 else "")
        lock = RunLock(out / f"{stem}.h5")
        if lock.run_file.exists() or lock.journal.exists():
            continue  # a run of that name already ran here
        try:
            lock._take(exclusive_create=True)
        except FileExistsError:
            continue  # reserved by another process (or left by one that died)
        if lock.run_file.exists() or lock.journal.exists():  # finished meanwhile
            lock.release()
            continue
        return lock
    raise StorageError(f"{out}: {MAX_SUFFIX} runs named {protocol_name}-{stamp} already; "
                       f"wait a second and try again ({time.strftime('%H:%M:%S')})")


def _masked(argv: list[str]) -> list[str]:
    """The command line without the values of ``--notify`` (URLs may hold tokens)."""
    out: list[str] = []
    hide = False
    for arg in argv:
        if hide:
            out.append("***")
            hide = False
        elif arg == "--notify":
            out.append(arg)
            hide = True
        elif arg.startswith("--notify="):
            out.append("--notify=***")
        else:
            out.append(arg)
    return out
