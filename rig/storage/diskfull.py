"""A full disk (or a file-size limit, or a quota) while a run is written.

Two lines of defence, both ending in `rig.errors.DiskFull`:

- **Before the disk is full.** `headroom` says how many bytes the run file may still
  grow: the free space of its file system and, if the process has one, its file-size
  limit (``ulimit -f``). The writer refuses to grow the file below a reserve, so that it
  can still close it cleanly, with its status, in the space it kept.
- **When a write failed anyway** (another process filled the disk, a quota, a reserve
  too small): HDF5 leaves its in-memory state of a file half-written after a failed
  write, and closing it, or only letting Python free its handles, then runs into freed
  memory (the segmentation fault of issue 10). `abandon` points the file's descriptor at
  an anonymous in-memory file first, so that HDF5's close writes there and succeeds,
  and the file on disk stays as it was at the failure: like after a ``kill -9``, which
  the crash tests show leaves every flushed sample readable and the file reopenable.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import re
import resource
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path
from typing import Any

from rig.errors import DamagedFile, DiskFull, StorageError

#: errnos that mean "no room": no space, past a file-size limit, over a quota
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})

_ERRNO_IN_TEXT = re.compile(r"errno = (\d+)")
#: HDF5 (through h5py) reports a failed write(2) in these words, errno or not
_WRITE_FAILED = ("file write failed", "unable to extend file", "write request failed",
                 "can't write", "unable to flush", "unable to write")

#: h5py files HDF5 could not close after a failed write; kept referenced for the rest of
#: the process, because freeing their handles is what crashes
_KEPT: list[Any] = []
#: (device, inode) of run files abandoned by this process: HDF5 may still hold them
ABANDONED: set[tuple[int, int]] = set()


def errno_of(exc: BaseException) -> int | None:
    """The errno of an OSError, or the one HDF5 wrote into its message (h5py raises a
    RuntimeError without errno for a failed flush or close)."""
    if isinstance(exc, OSError) and exc.errno:
        return int(exc.errno)
    m = _ERRNO_IN_TEXT.search(str(exc))
    return int(m.group(1)) if m else None


def is_write_failure(exc: BaseException) -> bool:
    """True if ``exc`` (from h5py or os) says that a write to the file failed."""
    if not isinstance(exc, OSError | RuntimeError):
        return False
    if errno_of(exc) in DISK_FULL_ERRNOS:
        return True
    text = str(exc).lower()
    return any(w in text for w in _WRITE_FAILED)


def is_disk_full(exc: BaseException) -> bool:
    return errno_of(exc) in DISK_FULL_ERRNOS


def size_limit() -> int | None:
    """The process's file-size limit (RLIMIT_FSIZE), bytes; None when unlimited."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY else int(soft)


def free_bytes(path: str | os.PathLike[str]) -> int | None:
    """Bytes an unprivileged process may still write on the file system of ``path``
    (or of its nearest existing parent); None if it cannot be asked."""
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        st = os.statvfs(p)
    except OSError:
        return None
    return int(st.f_bavail * st.f_frsize)


def headroom(path: str | os.PathLike[str]) -> tuple[int | None, str]:
    """How many more bytes the file at ``path`` may grow, and what limits it."""
    p = Path(path)
    free = free_bytes(p.parent)
    limit = size_limit()
    if limit is not None:
        try:
            size = p.stat().st_size
        except OSError:
            size = 0
        left = max(0, limit - size)
        if free is None or left < free:
            return left, f"the file-size limit of this process (ulimit -f: {human(limit)})"
    return free, f"free space on {p.parent}"


def human(n: float | None, digits: int = 3) -> str:
    """Bytes for a person: 1.5 GB, 12 MB, 900 B (decimal units, like df -H)."""
    if n is None:
        return "unknown"
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= scale:
            return f"{n / scale:.{digits}g} {unit}"
    return f"{int(n)} B"


def cause(exc: BaseException) -> str:
    """What the failed write said, in words: the errno's name when there is one."""
    e = errno_of(exc)
    if e == errno.ENOSPC:
        return "no space left on the device"
    if e == errno.EFBIG:
        return "the file reached the largest size allowed (ulimit -f, or the file system's)"
    if e == errno.EDQUOT:
        return "the disk quota of this user is exhausted"
    if e:
        return os.strerror(e)
    return str(exc).splitlines()[0][:200]


@contextlib.contextmanager
def _file_size_limit_lifted() -> Iterator[bool]:
    """Lift the soft file-size limit to the hard one for a moment (the in-memory file
    counts against it too); True if there is no limit left to hit."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft == hard:
        yield soft == resource.RLIM_INFINITY
        return
    resource.setrlimit(resource.RLIMIT_FSIZE, (hard, hard))
    try:
        yield hard == resource.RLIM_INFINITY
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def abandon(h5: Any, path: Path, handles: list[Any]) -> bool:
    """Close an h5py file whose write failed without writing to it again; True if HDF5
    closed it, False if it had to be kept open (unreferenced: never touched again).

    ``handles`` are the caller's other h5py objects of the file (datasets): they are
    kept with it when it cannot be closed.
    """
    with contextlib.suppress(OSError):
        st = path.stat()
        ABANDONED.add((st.st_dev, st.st_ino))
    fd: int | None = None
    with contextlib.suppress(Exception):
        fd = int(h5.id.get_vfd_handle())
    if fd is not None and fd >= 0 and hasattr(os, "memfd_create"):
        try:
            sink = os.memfd_create("rig-abandoned-run-file")
        except OSError:
            sink = -1
        if sink >= 0:
            os.dup2(sink, fd)  # from here on HDF5 writes into memory, not the disk
            os.close(sink)
            with _file_size_limit_lifted() as unlimited:
                if unlimited:
                    try:
                        h5.close()
                        handles.clear()
                        return True
                    except Exception:  # whatever it was, the file is kept below
                        pass
    _keep(h5, handles)
    return False


def _keep(h5: Any, handles: list[Any]) -> None:
    # One extra reference each, never released: Python never deallocates them, so h5py
    # never asks HDF5 to close what it cannot close (at exit too).
    for obj in (h5, *handles):
        _KEPT.append(obj)
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))
    handles.clear()


# ---- the messages --------------------------------------------------------------------
def refuse_below_reserve(path: Path, reserve: int, what: str,
                         last_flush: float | None = None) -> None:
    """Raise DiskFull, before anything is written, when ``path`` may grow by less than
    ``reserve`` bytes."""
    room, limited_by = headroom(path)
    if room is None or room >= reserve:
        return
    kept = ("everything flushed so far is in the file"
            + (f" (last flush {_clock(last_flush)})" if last_flush else ""))
    raise DiskFull(f"{path}: {what} refused: {human(room, 4)} left ({limited_by}), "
                   f"below the {human(reserve, 4)} the run keeps to close its file "
                   f"cleanly; {kept}. Free space, then `rig resume {path}`")


def failed_write(path: Path, exc: BaseException, what: str,
                 last_flush: float | None) -> StorageError:
    """The error for a write that failed: DiskFull when it is about room."""
    free = free_bytes(path.parent)
    kept = ("the file is readable up to its last flush"
            + (f" ({_clock(last_flush)})" if last_flush else ""))
    head = f"{path}: {what} failed: {cause(exc)}"
    if is_disk_full(exc):
        return DiskFull(f"{head}; {human(free)} free on {path.parent}; {kept}. "
                        f"Free space, then `rig resume {path}`")
    return StorageError(f"{head}; {kept}. Check the disk, then `rig resume {path}`")


def open_error(path: Path, exc: OSError, verb: str) -> StorageError:
    """The error for a run file HDF5 would not open for writing."""
    if is_disk_full(exc):
        return failed_write(path, exc, f"{verb} (opening for writing)", None)
    text = str(exc)
    if any(w in text for w in ("truncated", "signature", "checksum", "addr overflow")):
        return DamagedFile(f"{path}: cannot {verb} the run file, it is damaged: {text}")
    return StorageError(f"{path}: cannot {verb} the run file: {text}")


def _clock(wall: float) -> str:
    return datetime.fromtimestamp(wall).strftime("%H:%M:%S")
