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
import logging
import os
import platform
import socket
import sys
import time
import weakref
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TypeVar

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
)
from rig.storage.lock import RunLock, holder_is_this_process
from rig.storage.schema import (
    NX_CLASS,
    TIME_SUFFIX,
    UNITS,
    Attempt,
    Calibrations,
    Channel,
    Data,
    Entry,
    Events,
    Exit,
    Identity,
    Instrument,
    Kind,
    Node,
    Note,
    Plan,
    Protocol,
    RigConfig,
    Root,
    Software,
    Status,
    Summary,
    Table,
    Unit,
    Units,
    attempt_name,
    attempt_number,
    default_signal_rank,
    safe_name,
    unit_path,
)
from rig.storage.superblock import clear_status

log = logging.getLogger(__name__)
T = TypeVar("T")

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
EVENT_WIDTHS = {f: f.width for f in Events.fields() if f.dtype.startswith("S")}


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
        self._channels: list[tuple[str, str]] = []  # (name, kind), for the default plot
        self.ended = False

    def channel(self, name: str, units: str, *, rate_hz: float | None, t0_s: float,
                kind: str = "raw", dtype: Any = "f8", **attrs: Any) -> ChannelWriter:
        """An appendable channel dataset `name` with `units`; regular (t0_s + i/rate_hz)
        or, with rate_hz=None, irregular with a `<name>_time` dataset (s)."""
        chunk = chunk_length(rate_hz, np.dtype(dtype).itemsize)
        # in the reserve: a channel is made for samples already read (the refusal comes
        # before a read, `refuse_if_full`), and refusing it then would lose them
        with self._run._structure(grow=False) as h5:
            g = h5[self.path]
            extra = {Channel.T0_S: t0_s, Channel.KIND: kind, **attrs}
            if rate_hz is not None:
                extra[Channel.RATE_HZ] = float(rate_hz)
            else:
                extra[Channel.TIME] = f"{safe_name(name)}{TIME_SUFFIX}"
            create_dataset(g, name, units=units, dtype=dtype, chunk=chunk,
                            compression=self._run.compression, **extra)
            time_path = None
            if rate_hz is None:
                create_dataset(g, f"{name}{TIME_SUFFIX}", units="s", dtype="f8",
                                chunk=chunk, compression=self._run.compression,
                                **{Channel.KIND: Kind.TIME})
                time_path = f"{self.path}/{safe_name(name)}{TIME_SUFFIX}"
        w = ChannelWriter(self._run, f"{self.path}/{safe_name(name)}", time_path)
        self._writers.append(w)
        self._channels.append((safe_name(name), kind))
        return w

    def table(self, name: str, fields: Mapping[str, str], *,
              dtypes: Mapping[str, Any] | None = None, **attrs: Any) -> TableWriter:
        """A table group `name`: one appendable dataset per field, `fields` = field ->
        units ("" for none); dtypes default to f8 (counts may be i8, text fixed-length
        "S<bytes>" UTF-8: SWMR does not protect variable-length data)."""
        dtypes = dtypes or {}
        with self._run._structure(grow=False) as h5:  # for rows in hand, as `channel`
            g = h5[self.path].create_group(safe_name(name))
            g.attrs[NX_CLASS] = Table.NX_CLASS
            g.attrs[Table.KIND] = Kind.TABLE
            g.attrs[Table.FIELDS] = json.dumps(list(fields))
            for k, v in attrs.items():
                g.attrs[k] = attr_value(v)
            for f, units in fields.items():
                create_dataset(g, f, units=units, dtype=dtypes.get(f, "f8"),
                                chunk=chunk_length(None),
                                compression=self._run.compression)
        w = TableWriter(self._run, f"{self.path}/{safe_name(name)}", list(fields))
        self._writers.append(w)
        return w

    def refuse_if_full(self, what: str) -> None:
        """Raise DiskFull when the file is into its reserve: before reading samples."""
        self._run.refuse_if_full(what)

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
            g.attrs[Attempt.STATUS] = status
            g.attrs[Attempt.END_TIME] = now_iso()
            for k, v in summary.items():
                g.attrs[Summary.attr(k)] = attr_value(v)
            if status == Status.DONE:
                try:
                    self._show(h5)
                except (KeyError, ValueError, TypeError) as exc:  # the plot never costs the end
                    log.warning("%s: the default plot was not updated: %s", self.path, exc)
        self.ended = True
        self._run._units_ended += 1

    def _show(self, h5: h5py.File) -> None:
        """Link this attempt's best channel as the run's default plot (/entry/data),
        unless the plot already shows a better kind of channel (a pull's force stays
        the plot through a later tare)."""
        ranked = [(r, name) for name, kind in self._channels
                  if (r := default_signal_rank(name, kind)) is not None]
        if not ranked:
            return
        rank, name = min(ranked)
        entry = h5[Entry.PATH]
        data = entry.get(_child(entry, Data.PATH))
        if data is None:
            data = _group(entry, Data)
        shown = _text_of(data.attrs, Data.SIGNAL)
        if shown and data.get(shown, getlink=True) is not None:
            target = data.get(shown)  # None when the link dangles
            kind = _text_of(target.attrs, Channel.KIND) if target is not None else ""
            now = default_signal_rank(shown, kind)
            if now is not None and now < rank:
                return
            del data[shown]
        ds = h5[f"{self.path}/{name}"]
        # A soft link: the dataset keeps one name (a hard link would be walked, by
        # h5py's visititems, under whichever name sorts first)
        data[name] = h5py.SoftLink(ds.name)
        data.attrs[Data.SIGNAL] = name
        # no axis dataset: a time axis would double a long raw channel; the signal's
        # time is t0_s + i / rate_hz (NeXus: "." for a dimension without an axis)
        data.attrs[Data.AXES] = "."
        entry.attrs[Entry.DEFAULT] = _child(entry, Data.PATH)


class RunFile:
    """One run's HDF5 file; see docs/run-file.md for the layout.

    Every method may raise `DiskFull`. Before the disk is full (less than
    ``reserve_bytes`` left to the file) only growing the file is refused (a new unit, a
    flush of samples, `refuse_if_full` before a read): a channel or table for samples
    already read, the unit's end and `close` still work, in the reserve, and record what
    was read and why the run stopped. After a write that failed, the file is
    abandoned as it is on disk (`failure` says why): every method, `close` too, raises
    that same `DiskFull` again without calling HDF5.
    """

    ENTRY = Entry.PATH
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
        self._events = {f: Appendable(self, f"{Events.PATH}/{f}") for f in _EVENT_FIELDS}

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
            entry = h5[Entry.PATH]
            run.compression = str(entry.attrs.get(Entry.COMPRESSION, "gzip1"))
            n = int(entry.attrs.get(Entry.RESUMES, 0)) + 1
            entry.attrs[Entry.RESUMES] = n
            entry.attrs[Entry.STATUS] = Status.RUNNING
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

    def refuse_if_full(self, what: str) -> None:
        """Raise DiskFull (writing nothing) when the file may grow by less than its
        reserve. The engine asks before every read of samples, so that what it read is
        always stored: channels and tables for samples in hand are made in the reserve."""
        self._check_open()
        self._check_room(what)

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

    def read_attempt(self, unit_id: str, read: Callable[[h5py.Group], T]) -> T | None:
        """``read`` of the last attempt group of ``unit_id`` through the writer's own handle
        (for the thread that writes, between units: a display judging the pull just
        recorded by the report's rule); None when the unit has no attempt."""
        self._check_open()
        path = unit_path(unit_id)
        if path not in self._h5:
            return None
        ug = self._h5[path]
        last = max((k for k in ug if attempt_number(k) is not None),
                   key=lambda k: attempt_number(k) or 0, default=None)
        return None if last is None else read(ug[last])

    # ---- writing -------------------------------------------------------------------
    def unit(self, unit_id: str, params: Mapping[str, Any], *,
             label: str = "", index: int | None = None) -> UnitWriter:
        """A new attempt group of unit `unit_id` with its parameters as attributes."""
        with self._structure() as h5:
            path = unit_path(unit_id)
            if path in h5:
                ug = h5[path]
            else:
                ug = h5[Units.PATH].create_group(path.rsplit("/", 1)[-1])
                ug.attrs[NX_CLASS] = Unit.NX_CLASS
                ug.attrs[Unit.UNIT_ID] = unit_id
            attempt = sum(1 for k in ug if attempt_number(k) is not None) + 1
            g = ug.create_group(attempt_name(attempt))
            g.attrs[NX_CLASS] = Attempt.NX_CLASS
            g.attrs[Attempt.UNIT_ID] = unit_id
            g.attrs[Attempt.ATTEMPT] = attempt
            g.attrs[Attempt.LABEL] = label
            if index is not None:
                g.attrs[Attempt.INDEX] = index
            g.attrs[Attempt.START_TIME] = now_iso()
            g.attrs[Attempt.STATUS] = Status.RUNNING
            g.attrs[Attempt.PARAMS] = json.dumps(dict(params), default=str, sort_keys=True)
            for k, v in params.items():
                g.attrs[Attempt.param(k)] = attr_value(v)
            ug.attrs[Unit.ATTEMPTS] = attempt
        return UnitWriter(self, g.name, unit_id, attempt)

    def event(self, kind: str, message: str, *, t_s: float, unit_id: str | None = None,
              **data: Any) -> None:
        """One row of /entry/events: a trip, recovery, retry or decision."""
        self._check_open()
        row = {Events.KIND_FIELD: kind, Events.MESSAGE: message, Events.T_S: t_s,
               Events.WALL_TIME: now_iso(), Events.UNIT_ID: unit_id or "",
               Events.DATA: json.dumps(data, default=str, sort_keys=True)}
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
            e = h5[Entry.PATH]
            e.attrs[Entry.STATUS] = status
            e.attrs[Entry.REASON] = reason
            e.attrs[Entry.END_TIME] = now_iso()
            _entry_fields(e)
            g = e.require_group(Exit.PATH.rsplit("/", 1)[-1])
            g.attrs[NX_CLASS] = Exit.NX_CLASS
            g.attrs[Exit.STATUS] = status
            g.attrs[Exit.REASON] = reason
            g.attrs[Exit.END_TIME] = now_iso()
            for k, v in counts.items():
                g.attrs[Exit.count(k)] = int(v)
            g.attrs[Exit.COUNTS] = json.dumps({k: int(v) for k, v in counts.items()})
        with self._io("closing the run file"):
            self._h5.close()
        self.closed = True
        self._release()


_EVENT_FIELDS = tuple(Events.fields())


def _child(parent: h5py.Group, path: str) -> str:
    """The name, in ``parent``, of the schema's group at ``path``."""
    name = path.rsplit("/", 1)[-1]
    if f"{parent.name.rstrip('/')}/{name}" != path:
        raise StorageError(f"{path} is not a child of {parent.name}")
    return name


def _set_text(group: h5py.Group, name: str, text: str, **attrs: Any) -> None:
    """A scalar text dataset (written outside SWMR, never appended), replaced when it
    exists."""
    if name in group:
        del group[name]
    ds = group.create_dataset(name, data=text, dtype=STR)
    ds.attrs[UNITS] = ""
    for k, v in attrs.items():
        ds.attrs[k] = attr_value(v)


def _text_of(attrs: h5py.AttributeManager, name: str) -> str:
    v = attrs.get(name, "")
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


def _entry_fields(e: h5py.Group) -> None:
    """The NeXus fields of NXentry, from the entry's attributes (so that a file of an
    earlier version gets them when it is closed again)."""
    values = {Entry.TITLE_FIELD: Entry.TITLE, Entry.START_TIME_FIELD: Entry.START_TIME,
              Entry.END_TIME_FIELD: Entry.END_TIME, Entry.ENTRY_IDENTIFIER: Entry.RUN_ID}
    for fld, attr in values.items():
        if attr in e.attrs and (fld not in e or fld == Entry.END_TIME_FIELD):
            _set_text(e, fld, _text_of(e.attrs, attr))
    if Entry.PROGRAM_NAME not in e:
        _set_text(e, Entry.PROGRAM_NAME, "sonorig", version=rig.__version__)


def _note(group: h5py.Group, node: type[Note], text: str, *, media: str = "text/plain",
          file_name: str = "", **attrs: Any) -> None:
    note = _group(group, node)
    note.attrs[Note.TYPE] = media
    note.attrs[Note.FILE_NAME] = file_name
    _set_text(note, Note.DATA, text)
    _set_text(note, Note.TYPE_FIELD, media)
    _set_text(note, Note.FILE_NAME_FIELD, file_name)
    for k, v in attrs.items():
        note.attrs[k] = attr_value(v)


def _group(parent: h5py.Group, node: type[Node], name: str | None = None) -> h5py.Group:
    g = parent.create_group(name if name is not None else _child(parent, node.PATH))
    g.attrs[NX_CLASS] = node.NX_CLASS
    return g


def _write_header(h5: h5py.File, meta: RunMeta) -> None:
    sha = meta.protocol_sha256 or hashlib.sha256(meta.protocol_text.encode()).hexdigest()
    h5.attrs[Root.DEFAULT] = _child(h5, Entry.PATH)
    h5.attrs[Root.CREATOR] = f"sonorig {rig.__version__}"
    h5.attrs[Root.HDF5_VERSION] = h5py.version.hdf5_version
    h5.attrs[Root.H5PY_VERSION] = h5py.version.version
    h5.attrs[Root.FILE_TIME] = now_iso()
    e = _group(h5, Entry)
    e.attrs[Entry.RUN_ID] = meta.run_id
    e.attrs[Entry.TITLE] = meta.protocol_name
    e.attrs[Entry.START_TIME] = now_iso()
    e.attrs[Entry.STATUS] = Status.RUNNING
    e.attrs[Entry.COMPRESSION] = meta.compression
    e.attrs[Entry.RESUMES] = 0
    for k, v in meta.extra.items():
        e.attrs[k] = attr_value(v)
    _entry_fields(e)
    _note(e, Protocol, meta.protocol_text, media="text/yaml", file_name=meta.protocol_path,
          **{Protocol.SHA256: sha, Protocol.NAME: meta.protocol_name})
    prog = _group(e, Software)
    prog.attrs[Software.PROGRAM_NAME] = "sonorig"
    prog.attrs[Software.VERSION] = rig.__version__
    prog.attrs[Software.PYTHON] = sys.version.split()[0]
    prog.attrs[Software.PYTHON_IMPLEMENTATION] = platform.python_implementation()
    prog.attrs[Software.NUMPY] = np.__version__
    prog.attrs[Software.H5PY] = h5py.version.version
    prog.attrs[Software.HDF5] = h5py.version.hdf5_version
    prog.attrs[Software.HOST] = socket.gethostname()
    prog.attrs[Software.PLATFORM] = platform.platform()
    try:
        prog.attrs[Software.USER] = getpass.getuser()
    except (KeyError, OSError):  # no passwd entry in some containers
        prog.attrs[Software.USER] = ""
    prog.attrs[Software.PID] = os.getpid()
    inst = _group(e, Instrument)
    _note(inst, RigConfig, meta.rig_config_text, media="text/yaml",
          file_name=meta.rig_config_path)
    for role, ident in meta.instruments.items():
        g = _group(inst, Identity, safe_name(role))
        for k, v in ident.items():
            g.attrs[k] = attr_value(v)
    cal = _group(inst, Calibrations)
    for k, v in meta.calibrations.items():
        cal.attrs[k] = json.dumps(v, default=str, sort_keys=True)
    plan = _group(e, Plan)
    plan.attrs[Plan.SEED] = attr_value(meta.seed)
    plan.attrs[Plan.ORDER] = meta.order
    plan.attrs[Plan.N_UNITS] = len(meta.units)
    plan.create_dataset(Plan.UNIT_ID, data=[str(u.get("id", "")) for u in meta.units],
                        dtype=STR)
    plan.create_dataset(Plan.INDEX, data=np.array([int(u.get("index", i)) for i, u in
                                                   enumerate(meta.units)], dtype="i8"))
    plan.create_dataset(Plan.LABEL, data=[str(u.get("label", "")) for u in meta.units],
                        dtype=STR)
    plan.create_dataset(Plan.PARAMS, data=[json.dumps(dict(u.get("params", {})), default=str,
                                                      sort_keys=True) for u in meta.units],
                        dtype=STR)
    for name in Plan.fields():
        plan[name].attrs[UNITS] = name.units
    _group(e, Units)
    ev = _group(e, Events)
    ev.attrs[Events.KIND] = Kind.TABLE
    ev.attrs[Events.FIELDS] = json.dumps(list(_EVENT_FIELDS))
    for f in _EVENT_FIELDS:
        create_dataset(ev, f, units=f.units, dtype=f.dtype, chunk=256,
                        compression=meta.compression)
