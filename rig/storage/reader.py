"""Open a run file for reading, whatever state its writer left it in, in bounded time.

A run being written is read in SWMR mode; a cleanly closed one plainly; one whose writer
was killed inside a structure window (between SWMR phases) carries an "open for write"
flag that HDF5 refuses: it is read from a copy whose flag is cleared, so a reader never
changes the file a writer (or ``rig resume``) may still own.

A damaged file must answer in seconds, not hang. In SWMR mode HDF5 reads a metadata
block again when its checksum fails (the writer may be rewriting it), sleeping 1 ns,
2 ns, 4 ns ... between its 100 attempts: on a file cut short or overwritten that is
2**100 ns, forever (issue 10: `rig report` on a truncated file). Here SWMR reads get
`SWMR_READ_ATTEMPTS` (h5py does not expose H5Pset_metadata_read_attempts: it is called
through ctypes on the library h5py loaded). And the file's size is compared with the
end-of-file address its superblock records, so that a file cut short is named as such.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import tempfile
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py

from rig.errors import DamagedFile, StorageError
from rig.storage.schema import Attempt, Entry, Status, Units, attempt_number
from rig.storage.superblock import (
    SIGNATURE,
    Superblock,
    SuperblockError,
    clear_status,
    read_superblock,
)

#: Metadata read attempts of a SWMR reader: 2**24 ns, 17 ms of back-off in all per
#: damaged block, far longer than a writer takes to rewrite one.
SWMR_READ_ATTEMPTS = 24
#: How long a reader waits for a writer's structure window (milliseconds) to end.
WINDOW_WAIT_S = 1.0
#: How long a file open for writing may look shorter than its recorded end before it is
#: called truncated (a live writer records the new end just before extending the file).
EXTEND_WAIT_S = 0.1
_POLL_S = 0.02


@dataclass(frozen=True)
class FileState:
    """What the file system and the superblock say about a run file, before HDF5."""

    path: Path
    size: int  # bytes on disk
    superblock: Superblock | None  # None: an HDF5 layout rig.storage does not write

    @property
    def missing_bytes(self) -> int:
        """Bytes between the end of the file and where HDF5 recorded it ends."""
        sb = self.superblock
        return 0 if sb is None else max(0, sb.eof_addr + sb.base_addr - self.size)

    @property
    def writer(self) -> str:
        """"closed", "swmr" (being written, or its writer died in SWMR mode) or
        "window" (open for writing outside SWMR: a structure window, or a writer that
        died in one)."""
        sb = self.superblock
        if sb is None or not sb.open_for_write:
            return "closed"
        return "swmr" if sb.swmr else "window"

    @property
    def damage(self) -> str:
        """The damage seen without reading the file ("" when none)."""
        if not self.missing_bytes or self.superblock is None:
            return ""
        end = self.superblock.eof_addr + self.superblock.base_addr
        return (f"truncated: {self.size:,} of {end:,} bytes on disk ({self.missing_bytes:,}"
                " missing at the end: an interrupted copy or a full disk); what was "
                "written there is lost")


def file_state(path: str | os.PathLike[str]) -> FileState:
    """The `FileState` of ``path`` (``superblock`` None for an HDF5 file of another
    layout, or whose superblock is damaged: HDF5 will say); StorageError if it does not
    exist, DamagedFile (SuperblockError) if it is not an HDF5 file at all."""
    p = Path(path)
    deadline = time.monotonic() + EXTEND_WAIT_S
    while True:
        try:
            size = p.stat().st_size
        except FileNotFoundError as exc:
            raise StorageError(f"{p}: no such run file") from exc
        except OSError as exc:
            raise StorageError(f"{p}: cannot be read: {exc}") from exc
        try:
            sb: Superblock | None = read_superblock(p)
        except OSError as exc:
            raise StorageError(f"{p}: cannot be read: {exc}") from exc
        except SuperblockError:
            if not _is_hdf5(p):
                raise
            sb = None  # another HDF5 layout, or a damaged superblock: HDF5 will say
        state = FileState(p, size, sb)
        # a live writer records a new end of file just before it extends the file
        if not state.missing_bytes or state.writer == "closed" or time.monotonic() > deadline:
            return state
        time.sleep(_POLL_S)


def _is_hdf5(p: Path) -> bool:
    with open(p, "rb") as fh:
        return fh.read(len(SIGNATURE)) == SIGNATURE


# ---- bounded metadata reads --------------------------------------------------------
def _hdf5_library() -> ctypes.CDLL | None:
    """The HDF5 library h5py loaded (the process's own copy, not another one)."""
    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as fh:
            paths = {ln.split()[-1] for ln in fh if "libhdf5" in ln and "_hl" not in ln
                     and ".so" in ln}
    except OSError:
        return None
    for path in sorted(paths):
        with contextlib.suppress(OSError):
            lib = ctypes.CDLL(path)
            if hasattr(lib, "H5Pset_metadata_read_attempts"):
                fn = lib.H5Pset_metadata_read_attempts
                fn.argtypes = [ctypes.c_int64, ctypes.c_uint]
                fn.restype = ctypes.c_int
                return lib
    return None


_LIB: list[ctypes.CDLL | None] = []


def _bounded_fapl(attempts: int) -> h5py.h5p.PropFAID | None:
    """A file access property list with ``attempts`` metadata read attempts and file
    locking off (readers must never block the writer); None if it cannot be set."""
    if not _LIB:
        _LIB.append(_hdf5_library())
    lib = _LIB[0]
    if lib is None:
        return None
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    fapl.set_libver_bounds(h5py.h5f.LIBVER_EARLIEST, h5py.h5f.LIBVER_LATEST)
    fapl.set_file_locking(False, ignore_when_disabled=False)
    with h5py._objects.phil:  # h5py's lock around every HDF5 call
        ok = lib.H5Pset_metadata_read_attempts(fapl.id, attempts)
    return fapl if ok >= 0 else None


def _open_swmr(path: Path) -> h5py.File:
    fapl = _bounded_fapl(SWMR_READ_ATTEMPTS)
    if fapl is None:  # no bound possible: read a flag-cleared copy instead (plain mode)
        raise _NoBound(path)
    fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ,
                        fapl=fapl)
    return h5py.File(fid)


class _NoBound(Exception):
    """SWMR reads cannot be bounded on this platform."""


# ---- opening --------------------------------------------------------------------------
@contextlib.contextmanager
def open_run(path: str | os.PathLike[str]) -> Iterator[h5py.File]:
    """The run file at ``path`` as an open read-only h5py.File.

    Raises StorageError when it does not exist or cannot be read, DamagedFile when it is
    not an HDF5 file or its root cannot be read. A damaged file that opens is yielded:
    `file_state` names what is missing, and a read of a damaged part raises (OSError,
    RuntimeError or KeyError from h5py, see `damage_of`) within about 20 ms per block.
    """
    p = Path(path)
    with contextlib.ExitStack() as stack:
        f = _open(p, stack)
        stack.enter_context(f)
        try:
            list(f.attrs)
            if Entry.PATH in f:
                list(f[Entry.PATH].attrs)
        except (OSError, RuntimeError, KeyError) as exc:
            state = file_state(p)
            raise DamagedFile(f"{p}: damaged, {state.damage or 'its metadata'}: its root "
                              f"group or /entry cannot be read ({_first_line(exc)}). Use "
                              "a copy made before the damage, if there is one") from exc
        yield f


def _open(p: Path, stack: contextlib.ExitStack) -> h5py.File:
    state = file_state(p)
    deadline = time.monotonic() + WINDOW_WAIT_S
    last: BaseException | None = None
    while True:
        try:
            if state.writer == "closed" and not state.missing_bytes:
                # plain mode: one metadata read attempt, HDF5 checks the end of file
                return h5py.File(p, "r", locking=False)
            if state.writer == "swmr" or state.writer == "closed":
                # a truncated closed file too: HDF5 refuses it in plain mode, and in
                # SWMR mode reads what is left
                return _open_swmr(p)
        except _NoBound:
            break
        except OSError as exc:
            last = exc
            now = file_state(p)
            if state.writer == "closed" and now == state:  # not a writer's doing
                raise _damaged(p, state, exc) from exc
        # a structure window of a live writer lasts milliseconds; a dead one stays
        if time.monotonic() > deadline:
            break
        time.sleep(_POLL_S)
        state = file_state(p)
    return _open_copy(p, state, stack, last)


def _open_copy(p: Path, state: FileState, stack: contextlib.ExitStack,
               last: BaseException | None) -> h5py.File:
    """A copy of the file with its writer's flags cleared, read in plain mode."""
    tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="rig-read-"))
    copy = Path(tmp) / p.name
    try:
        shutil.copyfile(p, copy)
    except OSError as exc:
        raise StorageError(f"{p}: its writer left it open for writing and a copy to read "
                           f"could not be made in {tmp} ({exc})") from exc
    try:
        clear_status(copy)
        return h5py.File(copy, "r", locking=False)
    except OSError as exc:
        raise _damaged(p, state, exc, after_clear=True) from (last or exc)


def _damaged(p: Path, state: FileState, exc: BaseException, *,
             after_clear: bool = False) -> DamagedFile:
    what = state.damage or f"HDF5 cannot open it: {_first_line(exc)}"
    how = " even after clearing its writer's flags" if after_clear else ""
    return DamagedFile(f"{p}: damaged, cannot be read{how}: {what}. Use a copy made "
                       "before the damage, if there is one")


def _first_line(exc: BaseException) -> str:
    return str(exc).splitlines()[0][:300] if str(exc) else type(exc).__name__


# ---- what a damaged file still holds ---------------------------------------------------
_DAMAGE_WORDS = ("checksum", "truncated", "addr overflow", "address", "signature",
                 "read failed", "can't read", "unable to read", "unable to load",
                 "inflate", "decompress", "filter", "bad ", "corrupt", "past end",
                 "wrong", "invalid", "not a")


def damage_of(exc: BaseException) -> str | None:
    """What a read error from h5py says about the file's damage, or None when it is not
    about damage (a KeyError for an object that is simply not there)."""
    if not isinstance(exc, OSError | RuntimeError | KeyError | ValueError):
        return None
    text = _first_line(exc).strip("'\"")
    if isinstance(exc, KeyError | ValueError) and not any(w in text.lower()
                                                          for w in _DAMAGE_WORDS):
        return None
    return text


def readable_length(ds: h5py.Dataset, file_size: int) -> int:
    """How many leading elements of a chunked 1-D dataset lie in chunks that are whole in
    a file of ``file_size`` bytes (after them: cut off by a truncation, or never
    written). Reads only the chunk index."""
    n = ds.shape[0] if ds.shape else 0
    if ds.chunks is None or n == 0:
        return n
    chunk = ds.chunks[0]
    ends: dict[int, int] = {}

    def seen(info: h5py.h5d.StoreInfo) -> None:
        ends[info.chunk_offset[0]] = info.byte_offset + info.size

    if hasattr(ds.id, "chunk_iter"):
        ds.id.chunk_iter(seen)
    else:  # older HDF5: one chunk at a time
        for i in range(ds.id.get_num_chunks()):
            seen(ds.id.get_chunk_info(i))
    k = 0
    while k < n and ends.get(k, file_size + 1) <= file_size:
        k += chunk
    return min(k, n)


def cut_datasets(group: h5py.Group, file_size: int) -> str:
    """The chunked datasets under ``group`` whose chunks end past ``file_size`` (a file
    cut there), as "name: n of m samples"; "" when there is none."""
    cut: list[str] = []

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset) and obj.chunks is not None and obj.shape:
            n = readable_length(obj, file_size)
            if n < obj.shape[0]:
                cut.append(f"{name}: {n} of {obj.shape[0]} samples")

    group.visititems(visit)
    return ", ".join(cut[:3]) + (" ..." if len(cut) > 3 else "")


def units_done(f: h5py.File, planned: Iterable[str] | None = None) -> int:
    """Units with a done attempt, over every session of the run (the exit counts of a
    resumed run hold only its last session): the planned ones, or all without a plan.
    A unit whose group cannot be read (a damaged file) is not counted."""
    units = f.get(Units.PATH)
    if units is None:
        return 0
    wanted = set(planned) if planned is not None else None
    n = 0
    for uid in units:
        if wanted is not None and uid not in wanted:
            continue
        try:
            group = units[uid]
            done = isinstance(group, h5py.Group) and any(
                attempt_number(k) is not None and _status(group[k]) == Status.DONE
                for k in group)
        except (OSError, RuntimeError, KeyError):  # a damaged unit: not counted
            continue
        n += done
    return n


def _status(group: h5py.HLObject) -> str:
    v = group.attrs.get(Attempt.STATUS, "")
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
