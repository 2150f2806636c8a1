"""One HDF5 run file per run: NeXus-style, append-only, crash safe, readable while written.

Crash safety is HDF5's single-writer/multiple-reader mode (SWMR, HDF5 1.10 format): in it
the library orders its metadata writes so that the file on disk is consistent after every
flush, whatever happens next, and readers (`h5py.File(path, "r", swmr=True)`) can follow
it. SWMR only allows appending to existing datasets, so every structural change (a new
unit group, channel, table, attributes) is made in a short window outside it: the file is
closed cleanly (all buffers written, flags cleared), reopened for writing, changed, and
put back into SWMR mode before the next sample goes to disk. The file on disk is therefore
always either a cleanly closed file or an SWMR file. A writer that dies leaves the
superblock's "open for write" flag set; `RunFile.reopen` clears it (`superblock.py`) and
continues appending to the same file.

A full disk (or a file-size limit, or a quota) ends in `rig.errors.DiskFull`, never in a
crash: the writer keeps a reserve and refuses to grow the file into it, so that it can
still close the file cleanly; a write that fails anyway is answered by abandoning the
file as it is on disk (`diskfull.py`), readable up to its last flush and reopenable.

Samples are buffered in memory per dataset and written one whole chunk at a time
(`datasets.py`), so a `kill -9` loses at most what was appended since the last flush (at
most about one second of wall time with `maybe_flush`).
"""

from __future__ import annotations

import getpass
import hashlib
import json
import os
import platform
import socket
import sys
import time
import weakref
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import rig
from rig.errors import RunLocked, StorageError
from rig.storage import diskfull
from rig.storage.datasets import (
    COMPRESSION,
    Appendable,
    ChannelWriter,
    TableWriter,
    attr_value,
    chunk_length,
    create_dataset,
    safe_name,
)
from rig.storage.lock import RunLock, holder_is_this_process
from rig.storage.superblock import clear_status

FLUSH_INTERVAL_S = 1.0
#: Bytes the writer keeps free for a clean close (the buffered chunks, at most 512 KiB
#: per open dataset, and the metadata): below it, growing the file raises DiskFull.
RESERVE_BYTES = 64_000_000
#: The HDF5 1.10 file format: the oldest with SWMR, and the newest that the HDF5 tools of
#: today's Linux distributions (h5dump 1.10, HDFView) read. h5py's own library (2.0)
#: would otherwise write a format they refuse.
LIBVER = ("v110", "v110")
STR = h5py.string_dtype("utf-8")  # only in datasets written once, before SWMR
#: appendable text is fixed-length UTF-8 bytes: variable-length strings live in HDF5's
#: global heap, which SWMR does not protect (a reopened crashed file had dangling heap
#: references in the crash test); longer text is cut at a character boundary
EVENT_WIDTHS = {"kind": 32, "message": 512, "wall_time": 32, "unit_id": 128, "data": 2048}


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class RunMeta:
    """What a run file records at open."""

    run_id: str
    protocol_name: str
    protocol_text: str
    protocol_sha256: str = ""  # computed from protocol_text when empty
    protocol_path: str = ""
    rig_config_text: str = ""
    rig_config_path: str = ""
    calibrations: Mapping[str, Any] = field(default_factory=dict)  # name -> JSON-able
    instruments: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # role -> id
    units: Sequence[Mapping[str, Any]] = ()  # each: id, index, label, params
    seed: int | None = None
    order: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)  # more /entry attributes
    compression: str = "gzip1"


class UnitWriter:
    """The group of one attempt of one unit: /entry/units/<unit id>/attempt<n>."""

    def __init__(self, run: RunFile, path: str, unit_id: str, attempt: int) -> None:
        self._run = run
        self.path = path
        self.unit_id = unit_id
        self.attempt = attempt
        self._writers: list[ChannelWriter | TableWriter] = []
        self.ended = False

    def channel(self, name: str, units: str, *, rate_hz: float | None, t0_s: float,
                kind: str = "raw", dtype: Any = "f8", **attrs: Any) -> ChannelWriter:
        """An appendable channel dataset `name` with `units`; regular (t0_s + i/rate_hz)
        or, with rate_hz=None, irregular with a `<name>_time` dataset (s)."""
        chunk = chunk_length(rate_hz, np.dtype(dtype).itemsize)
        with self._run._structure() as h5:
            g = h5[self.path]
            extra = {"t0_s": t0_s, "kind": kind, **attrs}
            if rate_hz is not None:
                extra["rate_hz"] = float(rate_hz)
            else:
                extra["time"] = f"{safe_name(name)}_time"
            create_dataset(g, name, units=units, dtype=dtype, chunk=chunk,
                            compression=self._run.compression, **extra)
            time_path = None
            if rate_hz is None:
                create_dataset(g, f"{name}_time", units="s", dtype="f8", chunk=chunk,
                                compression=self._run.compression, kind="time")
                time_path = f"{self.path}/{safe_name(name)}_time"
        w = ChannelWriter(self._run, f"{self.path}/{safe_name(name)}", time_path)
        self._writers.append(w)
        return w

    def table(self, name: str, fields: Mapping[str, str], *,
              dtypes: Mapping[str, Any] | None = None, **attrs: Any) -> TableWriter:
        """A table group `name`: one appendable dataset per field, `fields` = field ->
        units ("" for none); dtypes default to f8 (counts may be i8, text fixed-length
        "S<bytes>" UTF-8: SWMR does not protect variable-length data)."""
        dtypes = dtypes or {}
        with self._run._structure() as h5:
            g = h5[self.path].create_group(safe_name(name))
            g.attrs["NX_class"] = "NXcollection"
            g.attrs["kind"] = "table"
            g.attrs["fields"] = json.dumps(list(fields))
            for k, v in attrs.items():
                g.attrs[k] = attr_value(v)
            for f, units in fields.items():
                create_dataset(g, f, units=units, dtype=dtypes.get(f, "f8"),
                                chunk=chunk_length(None),
                                compression=self._run.compression)
        w = TableWriter(self._run, f"{self.path}/{safe_name(name)}", list(fields))
        self._writers.append(w)
        return w

    def set_attrs(self, **attrs: Any) -> None:
        with self._run._structure(grow=False) as h5:
            for k, v in attrs.items():
                h5[self.path].attrs[k] = attr_value(v)

    def end(self, status: str, summary: Mapping[str, float | str]) -> None:
        """Close the unit's datasets and record its status and summary attributes."""
        for w in self._writers:
            w.close()
        with self._run._structure(grow=False) as h5:  # an end is kept even when full
            g = h5[self.path]
            g.attrs["status"] = status
            g.attrs["end_time"] = now_iso()
            for k, v in summary.items():
                g.attrs[f"summary_{k}"] = attr_value(v)
        self.ended = True
        self._run._units_ended += 1


class RunFile:
    """One run's HDF5 file; see docs/run-file.md for the layout.

    Every method may raise `DiskFull`. Before the disk is full (less than
    ``reserve_bytes`` left to the file) only growing the file is refused (a new unit,
    channel or table, a flush of samples): the unit's end and `close` still work, in the
    reserve, and record why the run stopped. After a write that failed, the file is
    abandoned as it is on disk (`failure` says why): every method, `close` too, raises
    that same `DiskFull` again without calling HDF5.
    """

    ENTRY = "/entry"
    reserve_bytes = RESERVE_BYTES

    def __init__(self, path: Path, h5: h5py.File, compression: str,
                 reserve_bytes: int | None = None, lock: RunLock | None = None) -> None:
        self.path = path
        self._lock = lock  # taken by this RunFile, released at close
        self._h5 = h5
        self._gen = 0  # bumped at every reopen; dataset handles are re-fetched
        self._swmr = False
        self._live: set[Appendable] = set()
        self._all: weakref.WeakSet[Appendable] = weakref.WeakSet()
        self.compression = compression
        if reserve_bytes is not None:
            self.reserve_bytes = int(reserve_bytes)
        self._last_flush = time.monotonic()
        self._last_flush_wall = time.time()
        self.flushes = 0
        self._units_ended = 0
        self.closed = False
        #: the DiskFull (or other failed write) that ended writing, if one did
        self.failure: StorageError | None = None
        self._events = {
            f: Appendable(self, f"{self.ENTRY}/events/{f}") for f in _EVENT_FIELDS
        }

    # ---- opening ------------------------------------------------------------------
    @staticmethod
    def _open(path: Path, mode: str) -> h5py.File:
        # locking off: SWMR readers in other processes must not block the writer's
        # reopen at a unit boundary (one writer per run: `rig.storage.lock.RunLock`)
        return h5py.File(path, mode, libver=LIBVER, locking=False)

    @staticmethod
    def _writer_lock(path: Path) -> RunLock | None:
        """This writer's lock on the run: taken here, or None when this process already
        holds it (``rig run`` / ``rig resume`` take it for the whole session); raises
        RunLocked when another process does."""
        try:
            return RunLock.acquire(path)
        except RunLocked:
            if holder_is_this_process(path):
                return None
            raise

    @classmethod
    def create(cls, path: str | os.PathLike[str], meta: RunMeta, *,
               reserve_bytes: int | None = None) -> RunFile:
        """Create the run file (refusing to overwrite) with everything known at open.
        Raises RunLocked when another process holds the run's lock."""
        p = Path(path)
        if p.exists():
            raise StorageError(f"{p} exists: a run file is never overwritten "
                               "(use RunFile.reopen to continue it)")
        if meta.compression not in COMPRESSION:
            raise StorageError(f"compression {meta.compression!r}: one of {list(COMPRESSION)}")
        reserve = cls.reserve_bytes if reserve_bytes is None else int(reserve_bytes)
        diskfull.refuse_below_reserve(p, reserve, "creating the run file")
        lock = cls._writer_lock(p)
        try:
            run = cls._create(p, meta, reserve, lock)
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        with run._io("starting SWMR mode"):
            run._ensure_swmr()
        return run

    @classmethod
    def _create(cls, p: Path, meta: RunMeta, reserve: int, lock: RunLock | None) -> RunFile:
        tmp = p.with_name(p.name + ".creating")
        try:
            h5 = cls._open(tmp, "w")
        except OSError as exc:
            raise diskfull.open_error(tmp, exc, "create") from exc
        try:
            _write_header(h5, meta)
            h5.flush()
        except BaseException as exc:
            if diskfull.is_write_failure(exc):
                diskfull.abandon(h5, tmp, [])
                tmp.unlink(missing_ok=True)
                raise diskfull.failed_write(p, exc, "creating the run file", None) from exc
            h5.close()
            tmp.unlink(missing_ok=True)
            raise
        h5.close()
        os.replace(tmp, p)  # the run file appears complete with its header, or not at all
        return cls(p, cls._open(p, "r+"), meta.compression, reserve, lock)

    @classmethod
    def reopen(cls, path: str | os.PathLike[str], *,
               reserve_bytes: int | None = None) -> RunFile:
        """Continue a run file (after a clean close, an interruption, a crash or a full
        disk); raises DiskFull while there is still no room, DamagedFile if the file
        cannot be continued, RunLocked when another process writes it."""
        p = Path(path)
        if not p.exists():
            raise StorageError(f"{p}: no such run file")
        st = p.stat()
        if (st.st_dev, st.st_ino) in diskfull.ABANDONED:
            raise StorageError(f"{p}: this process abandoned the file after a failed "
                               "write and HDF5 may still hold it: continue it from a new "
                               f"process (`rig resume {p}`)")
        reserve = cls.reserve_bytes if reserve_bytes is None else int(reserve_bytes)
        diskfull.refuse_below_reserve(p, reserve, "reopening the run file")
        lock = cls._writer_lock(p)
        try:
            run, recovered, n = cls._reopen(p, reserve, lock)
        except BaseException:
            if lock is not None:
                lock.release()
            raise
        run.event("resume", "run file reopened" + (" after a crash" if recovered else ""),
                  t_s=float("nan"), resume=n, recovered_from_crash=int(recovered))
        return run

    @classmethod
    def _reopen(cls, p: Path, reserve: int,
                lock: RunLock | None) -> tuple[RunFile, bool, int]:
        recovered = clear_status(p)
        try:
            h5 = cls._open(p, "r+")
        except OSError as exc:
            raise diskfull.open_error(p, exc, "reopen") from exc
        run = cls(p, h5, "gzip1", reserve, lock)
        with run._io("reopening the run file"):
            entry = h5[cls.ENTRY]
            run.compression = str(entry.attrs.get("compression", "gzip1"))
            n = int(entry.attrs.get("resumes", 0)) + 1
            entry.attrs["resumes"] = n
            entry.attrs["status"] = "running"
        return run, recovered, n

    # ---- a full disk ----------------------------------------------------------------
    @contextmanager
    def _io(self, what: str) -> Iterator[None]:
        """Around every HDF5 call that may write: a failed write abandons the file (no
        HDF5 call on it again) and becomes DiskFull (or StorageError for other errors)."""
        if self.failure is not None:
            raise self.failure
        try:
            yield
        except (OSError, RuntimeError) as exc:
            if self.failure is None and diskfull.is_write_failure(exc):
                self._abandon(exc, what)
                raise self.failure from exc  # type: ignore[misc]
            raise

    def _abandon(self, exc: BaseException, what: str) -> None:
        self.failure = diskfull.failed_write(self.path, exc, what, self._last_flush_wall)
        handles = [h for a in list(self._all) if (h := a.handle()) is not None]
        diskfull.abandon(self._h5, self.path, handles)
        self.closed = True
        self._live.clear()
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _check_room(self, what: str) -> None:
        """Refuse to grow the file into the reserve kept for closing it cleanly."""
        diskfull.refuse_below_reserve(self.path, self.reserve_bytes, what, self._last_flush_wall)

    # ---- SWMR / structure windows ---------------------------------------------------
    def _ensure_swmr(self) -> None:
        if not self._swmr:
            self._h5.flush()
            self._h5.swmr_mode = True
            self._swmr = True

    @contextmanager
    def _structure(self, *, grow: bool = True) -> Iterator[h5py.File]:
        self._check_open()
        if grow:
            self._check_room("adding to the run file's structure")
        with self._io("changing the run file's structure"):
            if self._swmr:  # SWMR allows no new objects: close cleanly, reopen, change
                for a in list(self._live):
                    a.flush()
                self._h5.flush()  # a full disk fails here, before the close
                self._h5.close()
                self._h5 = self._open(self.path, "r+")
                self._gen += 1
                self._swmr = False
            yield self._h5
            # On disk before the caller goes on: the journal may next say "unit done",
            # and a kill then must find the unit's status in the file (readable once
            # its writer flag is cleared, as `open_run` and `reopen` do).
            self._h5.flush()

    def _check_open(self) -> None:
        if self.failure is not None:
            raise self.failure
        if self.closed:
            raise StorageError(f"{self.path} is closed")

    # ---- writing -------------------------------------------------------------------
    def unit(self, unit_id: str, params: Mapping[str, Any], *,
             label: str = "", index: int | None = None) -> UnitWriter:
        """A new attempt group of unit `unit_id` with its parameters as attributes."""
        with self._structure() as h5:
            units = h5[f"{self.ENTRY}/units"]
            name = safe_name(unit_id)
            if name in units:
                ug = units[name]
            else:
                ug = units.create_group(name)
                ug.attrs["NX_class"] = "NXcollection"
                ug.attrs["unit_id"] = unit_id
            attempt = sum(1 for k in ug if k.startswith("attempt")) + 1
            g = ug.create_group(f"attempt{attempt}")
            g.attrs["NX_class"] = "NXsubentry"
            g.attrs["unit_id"] = unit_id
            g.attrs["attempt"] = attempt
            g.attrs["label"] = label
            if index is not None:
                g.attrs["index"] = index
            g.attrs["start_time"] = now_iso()
            g.attrs["status"] = "running"
            g.attrs["params"] = json.dumps(dict(params), default=str, sort_keys=True)
            for k, v in params.items():
                g.attrs[f"param_{k}"] = attr_value(v)
            ug.attrs["attempts"] = attempt
        return UnitWriter(self, g.name, unit_id, attempt)

    def event(self, kind: str, message: str, *, t_s: float, unit_id: str | None = None,
              **data: Any) -> None:
        """One row of /entry/events: a trip, recovery, retry or decision."""
        self._check_open()
        row = {"kind": kind, "message": message, "t_s": t_s, "wall_time": now_iso(),
               "unit_id": unit_id or "", "data": json.dumps(data, default=str,
                                                            sort_keys=True)}
        for f, a in self._events.items():
            a.append([row[f]])

    def flush(self) -> None:
        """Write every buffered sample and make the file consistent on disk."""
        self._check_open()
        self._check_room("flushing samples")
        with self._io("flushing samples"):
            for a in list(self._live):
                a.flush()
            self._ensure_swmr()
            self._h5.flush()
        self._last_flush = time.monotonic()
        self._last_flush_wall = time.time()
        self.flushes += 1

    def maybe_flush(self) -> None:
        """Flush when at least FLUSH_INTERVAL_S of wall time passed since the last."""
        if time.monotonic() - self._last_flush >= FLUSH_INTERVAL_S:
            self.flush()

    def close(self, status: str, reason: str, counts: Mapping[str, int]) -> None:
        """Record the exit status, reason and counts, and close the file cleanly. After a
        write failed (`failure`) it raises that DiskFull again, writing nothing: the
        status could not be recorded, the caller must say so (and exit 3)."""
        self._check_open()
        for a in list(self._live):
            a.close()
        with self._structure(grow=False) as h5:
            e = h5[self.ENTRY]
            e.attrs["status"] = status
            e.attrs["reason"] = reason
            e.attrs["end_time"] = now_iso()
            g = e.require_group("exit")
            g.attrs["NX_class"] = "NXcollection"
            g.attrs["status"] = status
            g.attrs["reason"] = reason
            g.attrs["end_time"] = now_iso()
            for k, v in counts.items():
                g.attrs[f"count_{k}"] = int(v)
            g.attrs["counts"] = json.dumps({k: int(v) for k, v in counts.items()})
        with self._io("closing the run file"):
            self._h5.close()
        self.closed = True
        self._release()


_EVENT_FIELDS = ("kind", "message", "t_s", "wall_time", "unit_id", "data")


def _text(group: h5py.Group, key: str, text: str, **attrs: Any) -> None:
    note = group.create_group(key)
    note.attrs["NX_class"] = "NXnote"
    note.attrs["type"] = attrs.pop("type", "text/plain")
    note.create_dataset("data", data=text, dtype=STR).attrs["units"] = ""
    for k, v in attrs.items():
        note.attrs[k] = attr_value(v)


def _write_header(h5: h5py.File, meta: RunMeta) -> None:
    sha = meta.protocol_sha256 or hashlib.sha256(meta.protocol_text.encode()).hexdigest()
    h5.attrs["default"] = "entry"
    h5.attrs["creator"] = f"sonorig {rig.__version__}"
    h5.attrs["HDF5_Version"] = h5py.version.hdf5_version
    h5.attrs["h5py_version"] = h5py.version.version
    h5.attrs["file_time"] = now_iso()
    e = h5.create_group("entry")
    e.attrs["NX_class"] = "NXentry"
    e.attrs["run_id"] = meta.run_id
    e.attrs["title"] = meta.protocol_name
    e.attrs["start_time"] = now_iso()
    e.attrs["status"] = "running"
    e.attrs["compression"] = meta.compression
    e.attrs["resumes"] = 0
    for k, v in meta.extra.items():
        e.attrs[k] = attr_value(v)
    _text(e, "protocol", meta.protocol_text, type="text/yaml", sha256=sha,
          name=meta.protocol_name, file_name=meta.protocol_path)
    prog = e.create_group("software")
    prog.attrs["NX_class"] = "NXcollection"
    prog.attrs["program_name"] = "sonorig"
    prog.attrs["version"] = rig.__version__
    prog.attrs["python"] = sys.version.split()[0]
    prog.attrs["python_implementation"] = platform.python_implementation()
    prog.attrs["numpy"] = np.__version__
    prog.attrs["h5py"] = h5py.version.version
    prog.attrs["hdf5"] = h5py.version.hdf5_version
    prog.attrs["host"] = socket.gethostname()
    prog.attrs["platform"] = platform.platform()
    try:
        prog.attrs["user"] = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry in some containers
        prog.attrs["user"] = ""
    prog.attrs["pid"] = os.getpid()
    inst = e.create_group("instrument")
    inst.attrs["NX_class"] = "NXinstrument"
    _text(inst, "rig_config", meta.rig_config_text, type="text/yaml",
          file_name=meta.rig_config_path)
    for role, ident in meta.instruments.items():
        g = inst.create_group(safe_name(role))
        g.attrs["NX_class"] = "NXcollection"
        for k, v in ident.items():
            g.attrs[k] = attr_value(v)
    cal = inst.create_group("calibrations")
    cal.attrs["NX_class"] = "NXcollection"
    for k, v in meta.calibrations.items():
        cal.attrs[k] = json.dumps(v, default=str, sort_keys=True)
    plan = e.create_group("plan")
    plan.attrs["NX_class"] = "NXcollection"
    plan.attrs["seed"] = attr_value(meta.seed)
    plan.attrs["order"] = meta.order
    plan.attrs["n_units"] = len(meta.units)
    plan.create_dataset("unit_id", data=[str(u.get("id", "")) for u in meta.units], dtype=STR)
    plan.create_dataset("index", data=np.array([int(u.get("index", i)) for i, u in
                                                enumerate(meta.units)], dtype="i8"))
    plan.create_dataset("label", data=[str(u.get("label", "")) for u in meta.units], dtype=STR)
    plan.create_dataset("params", data=[json.dumps(dict(u.get("params", {})), default=str,
                                                   sort_keys=True) for u in meta.units],
                        dtype=STR)
    for name in ("unit_id", "index", "label", "params"):
        plan[name].attrs["units"] = ""
    units = e.create_group("units")
    units.attrs["NX_class"] = "NXcollection"
    ev = e.create_group("events")
    ev.attrs["NX_class"] = "NXcollection"
    ev.attrs["kind"] = "table"
    ev.attrs["fields"] = json.dumps(list(_EVENT_FIELDS))
    for f in _EVENT_FIELDS:
        create_dataset(ev, f, units="s" if f == "t_s" else "",
                        dtype="f8" if f == "t_s" else f"S{EVENT_WIDTHS[f]}", chunk=256,
                        compression=meta.compression)
