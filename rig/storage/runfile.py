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

Samples are buffered in memory per dataset and written one whole chunk at a time, plus
the partial chunk at each flush, so a `kill -9` loses at most what was appended since the
last flush (at most about one second of wall time with `maybe_flush`). A whole chunk that
the filter would not shrink (sensor noise: deflate-1 saves ~4 % on accelerometer
snapshots at ~200 ns a sample) is written as it is with the filter masked off in the
chunk index (HDF5's direct chunk write), which every HDF5 reader decodes.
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
import zlib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import rig
from rig.errors import RigError
from rig.storage.superblock import clear_status

#: Compression filters a run file may use; "gzip1" is the default: deflate is in every
#: HDF5 library, so h5dump, HDFView and other viewers read the data, which they cannot
#: do for h5py's own lzf filter (see docs/run-file.md
#: and `python -m rig.bench acquisition` for the measured trade-off).
COMPRESSION: dict[str, dict[str, Any]] = {
    "lzf": {"compression": "lzf"},
    "gzip1": {"compression": "gzip", "compression_opts": 1},
    "none": {},
}

FLUSH_INTERVAL_S = 1.0
#: The HDF5 1.10 file format: the oldest with SWMR, and the newest that the HDF5 tools of
#: today's Linux distributions (h5dump 1.10, HDFView) read. h5py's own library (2.0)
#: would otherwise write a format they refuse.
LIBVER = ("v110", "v110")
STR = h5py.string_dtype("utf-8")  # only in datasets written once, before SWMR
#: appendable text is fixed-length UTF-8 bytes: variable-length strings live in HDF5's
#: global heap, which SWMR does not protect (a reopened crashed file had dangling heap
#: references in the crash test); longer text is cut at a character boundary
EVENT_WIDTHS = {"kind": 32, "message": 512, "wall_time": 32, "unit_id": 128, "data": 2048}


def fixed_text(values: Any, width: int) -> np.ndarray:
    """Strings as UTF-8 bytes of at most `width` bytes each (cut, never mis-encoded)."""
    out = []
    for v in np.atleast_1d(np.asarray(values, dtype=object)):
        b = v if isinstance(v, bytes) else str(v).encode()
        out.append(b[:width].decode("utf-8", "ignore").encode())
    return np.array(out, dtype=f"S{width}")


class StorageError(RigError):
    """The run file cannot be created, reopened or written as asked."""


def now_iso() -> str:
    return datetime.now(UTC).isoformat(timespec="milliseconds")


def _attr(value: Any) -> Any:
    """An attribute value h5py stores natively; anything else as JSON text."""
    if value is None:
        return "none"
    if isinstance(value, bool | int | float | str | np.integer | np.floating):
        return value
    return json.dumps(value, default=str, sort_keys=True)


def _safe_name(name: str) -> str:
    if not name or name in (".", ".."):
        raise StorageError(f"invalid HDF5 name {name!r}")
    return name.replace("/", "_")


def chunk_length(rate_hz: float | None, itemsize: int = 8) -> int:
    """Samples per chunk: about 10 s of data, a power of two, 256 .. 64 Ki samples and at
    most 512 KiB, so a flush rewrites little and a long run has few chunks."""
    if rate_hz is None:
        n = 1024
    else:
        n = 1 << max(8, int(np.ceil(np.log2(max(rate_hz * 10.0, 1.0)))))
    return int(min(n, 65536, max(256, (512 * 1024) // itemsize)))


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


class _Appendable:
    """One appendable 1-D dataset, buffered in memory and written by whole chunks."""

    def __init__(self, run: RunFile, path: str) -> None:
        self._run = run
        self.path = path
        ds = run._h5[path]
        self.dtype = ds.dtype
        self.chunk = ds.chunks[0]
        self.written = ds.shape[0]  # samples on disk (the last chunk may be partial)
        self._buf = np.empty(self.chunk, dtype=self.dtype)
        self._n = 0  # samples in _buf; _buf starts at self._start on disk
        self._start = self.written - self.written % self.chunk
        if self._start < self.written:  # resume: reload the partial last chunk
            self._n = self.written - self._start
            self._buf[: self._n] = ds[self._start : self.written]
        self._ds: h5py.Dataset | None = None
        self._gen = -1
        self._skip_ok: bool | None = None
        run._live.add(self)

    @property
    def length(self) -> int:
        """Samples appended so far (on disk or buffered)."""
        return self._start + self._n

    def _dataset(self) -> h5py.Dataset:
        if self._gen != self._run._gen:  # the file was reopened since
            self._ds = self._run._h5[self.path]
            self._gen = self._run._gen
        assert self._ds is not None
        return self._ds

    def _write(self, start: int, data: np.ndarray) -> None:
        self._run._ensure_swmr()
        ds = self._dataset()
        end = start + len(data)
        if end > ds.shape[0]:
            ds.resize((end,))
        c = self.chunk
        if self._may_skip_filter(ds) and start % c == 0 and len(data) >= c:
            # Whole chunks: each one that does not compress (sensor noise, e.g. the
            # accelerometer's snapshots) is stored as it is, its filter masked off in
            # the chunk index as HDF5 allows: every reader decodes it, and the deflate
            # that would have saved nothing is not paid for.
            k = len(data) // c * c
            for i in range(0, k, c):
                chunk = data[i:i + c]
                if _incompressible(chunk):
                    ds.id.write_direct_chunk((start + i,), chunk.tobytes(), filter_mask=1)
                else:
                    ds[start + i:start + i + c] = chunk
            if k < len(data):
                ds[start + k:end] = data[k:]
        else:
            ds[start:end] = data
        self.written = max(self.written, end)

    def _may_skip_filter(self, ds: h5py.Dataset) -> bool:
        if self._skip_ok is None:  # one filter (deflate or lzf) on native numbers
            self._skip_ok = (ds.compression in ("gzip", "lzf") and not ds.shuffle
                             and not ds.fletcher32 and ds.scaleoffset is None
                             and ds.dtype.kind in "fiu" and ds.dtype.isnative)
        return self._skip_ok

    def append(self, values: Any) -> None:
        if self.dtype.kind == "S":
            values = fixed_text(values, self.dtype.itemsize)
        v = np.asarray(values, dtype=self.dtype)
        if v.ndim != 1:
            v = v.reshape(-1)
        i, n, c = 0, len(v), self.chunk
        if self._n + n < c:  # the common case: the block fits in the chunk buffer
            self._buf[self._n : self._n + n] = v
            self._n += n
            return
        while i < n:
            if self._n == 0 and n - i >= c:  # whole chunks straight from the caller
                k = (n - i) // c * c
                self._write(self._start, v[i : i + k])
                self._start += k
                i += k
                continue
            k = min(c - self._n, n - i)
            self._buf[self._n : self._n + k] = v[i : i + k]
            self._n += k
            i += k
            if self._n == c:
                self._write(self._start, self._buf)
                self._start += c
                self._n = 0

    def flush(self) -> None:
        """Write the partial chunk (rewritten later when it fills)."""
        if self._start + self._n > self.written:
            self._write(self._start, self._buf[: self._n])

    def close(self) -> None:
        self.flush()
        self._run._live.discard(self)


#: A whole chunk is stored unfiltered when deflate-1 would not make a probe of its first
#: PROBE_SAMPLES smaller than INCOMPRESSIBLE of its size.
PROBE_SAMPLES = 4096
INCOMPRESSIBLE = 0.9


def _incompressible(chunk: np.ndarray) -> bool:
    probe = np.ascontiguousarray(chunk[:PROBE_SAMPLES]).tobytes()
    return len(zlib.compress(probe, 1)) > INCOMPRESSIBLE * len(probe)


def _create_dataset(group: h5py.Group, name: str, *, units: str, dtype: Any, chunk: int,
                    compression: str, **attrs: Any) -> h5py.Dataset:
    opts = COMPRESSION[compression] if np.dtype(dtype).kind != "O" else {}
    ds = group.create_dataset(_safe_name(name), shape=(0,), maxshape=(None,), dtype=dtype,
                              chunks=(chunk,), shuffle=False, **opts)
    ds.attrs["units"] = units
    for k, v in attrs.items():
        ds.attrs[k] = _attr(v)
    return ds


class ChannelWriter:
    """One channel: samples at `rate_hz` from `t0_s`, or irregular with timestamps."""

    def __init__(self, run: RunFile, path: str, time_path: str | None) -> None:
        self._run = run
        self._data = _Appendable(run, path)
        self._time = _Appendable(run, time_path) if time_path else None
        self.path = path

    def set_attrs(self, **attrs: Any) -> None:
        """Attributes of the channel's dataset (a structure change: not per block)."""
        with self._run._structure() as h5:
            for k, v in attrs.items():
                h5[self.path].attrs[k] = _attr(v)

    @property
    def length(self) -> int:
        return self._data.length

    def append(self, values: np.ndarray, t_s: np.ndarray | None = None) -> None:
        """Append samples; `t_s` (s, hardware time) is required iff the channel is
        irregular (created with rate_hz=None)."""
        if self._time is None:
            if t_s is not None:
                raise StorageError(f"{self.path}: a regular channel takes no timestamps")
            self._data.append(values)
            return
        v = np.asarray(values).reshape(-1)
        t = np.asarray(t_s, dtype="f8").reshape(-1)
        if t.shape != v.shape:
            raise StorageError(f"{self.path}: {len(v)} values but {len(t)} timestamps")
        self._data.append(v)
        self._time.append(t)

    def close(self) -> None:
        self._data.close()
        if self._time is not None:
            self._time.close()


class TableWriter:
    """A table as a group of equal-length appendable datasets, one per field."""

    def __init__(self, run: RunFile, path: str, fields: Sequence[str]) -> None:
        self.path = path
        self._cols = {f: _Appendable(run, f"{path}/{f}") for f in fields}

    @property
    def length(self) -> int:
        return next(iter(self._cols.values())).length if self._cols else 0

    def append(self, **columns: np.ndarray | float | str) -> None:
        """Append rows: every field, each a scalar (one row) or an array (as many rows)."""
        if columns.keys() != self._cols.keys():
            raise StorageError(f"{self.path}: fields {sorted(columns)} given, "
                               f"{sorted(self._cols)} expected")
        n = None
        for v in columns.values():
            m = np.size(v)
            if n is not None and m != n:
                raise StorageError(f"{self.path}: columns of different lengths")
            n = m
        for k, v in columns.items():
            self._cols[k].append(np.atleast_1d(v))

    def close(self) -> None:
        for c in self._cols.values():
            c.close()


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
                extra["time"] = f"{_safe_name(name)}_time"
            _create_dataset(g, name, units=units, dtype=dtype, chunk=chunk,
                            compression=self._run.compression, **extra)
            time_path = None
            if rate_hz is None:
                _create_dataset(g, f"{name}_time", units="s", dtype="f8", chunk=chunk,
                                compression=self._run.compression, kind="time")
                time_path = f"{self.path}/{_safe_name(name)}_time"
        w = ChannelWriter(self._run, f"{self.path}/{_safe_name(name)}", time_path)
        self._writers.append(w)
        return w

    def table(self, name: str, fields: Mapping[str, str], *,
              dtypes: Mapping[str, Any] | None = None, **attrs: Any) -> TableWriter:
        """A table group `name`: one appendable dataset per field, `fields` = field ->
        units ("" for none); dtypes default to f8 (counts may be i8, text fixed-length
        "S<bytes>" UTF-8: SWMR does not protect variable-length data)."""
        dtypes = dtypes or {}
        with self._run._structure() as h5:
            g = h5[self.path].create_group(_safe_name(name))
            g.attrs["NX_class"] = "NXcollection"
            g.attrs["kind"] = "table"
            g.attrs["fields"] = json.dumps(list(fields))
            for k, v in attrs.items():
                g.attrs[k] = _attr(v)
            for f, units in fields.items():
                _create_dataset(g, f, units=units, dtype=dtypes.get(f, "f8"),
                                chunk=chunk_length(None),
                                compression=self._run.compression)
        w = TableWriter(self._run, f"{self.path}/{_safe_name(name)}", list(fields))
        self._writers.append(w)
        return w

    def set_attrs(self, **attrs: Any) -> None:
        with self._run._structure() as h5:
            for k, v in attrs.items():
                h5[self.path].attrs[k] = _attr(v)

    def end(self, status: str, summary: Mapping[str, float | str]) -> None:
        """Close the unit's datasets and record its status and summary attributes."""
        for w in self._writers:
            w.close()
        with self._run._structure() as h5:
            g = h5[self.path]
            g.attrs["status"] = status
            g.attrs["end_time"] = now_iso()
            for k, v in summary.items():
                g.attrs[f"summary_{k}"] = _attr(v)
        self.ended = True
        self._run._units_ended += 1


class RunFile:
    """One run's HDF5 file; see docs/run-file.md for the layout."""

    ENTRY = "/entry"

    def __init__(self, path: Path, h5: h5py.File, compression: str) -> None:
        self.path = path
        self._h5 = h5
        self._gen = 0  # bumped at every reopen; dataset handles are re-fetched
        self._swmr = False
        self._live: set[_Appendable] = set()
        self.compression = compression
        self._last_flush = time.monotonic()
        self.flushes = 0
        self._units_ended = 0
        self.closed = False
        self._events = {
            f: _Appendable(self, f"{self.ENTRY}/events/{f}") for f in _EVENT_FIELDS
        }

    # ---- opening ------------------------------------------------------------------
    @staticmethod
    def _open(path: Path, mode: str) -> h5py.File:
        # locking off: SWMR readers in other processes must not block the writer's
        # reopen at a unit boundary (single writer is the engine's job: the journal)
        return h5py.File(path, mode, libver=LIBVER, locking=False)

    @classmethod
    def create(cls, path: str | os.PathLike[str], meta: RunMeta) -> RunFile:
        """Create the run file (refusing to overwrite) with everything known at open."""
        p = Path(path)
        if p.exists():
            raise StorageError(f"{p} exists: a run file is never overwritten "
                               "(use RunFile.reopen to continue it)")
        if meta.compression not in COMPRESSION:
            raise StorageError(f"compression {meta.compression!r}: one of {list(COMPRESSION)}")
        tmp = p.with_name(p.name + ".creating")
        h5 = cls._open(tmp, "w")
        try:
            _write_header(h5, meta)
        except BaseException:
            h5.close()
            tmp.unlink(missing_ok=True)
            raise
        h5.close()
        os.replace(tmp, p)  # the run file appears complete with its header, or not at all
        run = cls(p, cls._open(p, "r+"), meta.compression)
        run._ensure_swmr()
        return run

    @classmethod
    def reopen(cls, path: str | os.PathLike[str]) -> RunFile:
        """Continue a run file (after a clean close, an interruption or a crash)."""
        p = Path(path)
        if not p.exists():
            raise StorageError(f"{p}: no such run file")
        recovered = clear_status(p)
        h5 = cls._open(p, "r+")
        entry = h5[cls.ENTRY]
        compression = str(entry.attrs.get("compression", "gzip1"))
        n = int(entry.attrs.get("resumes", 0)) + 1
        entry.attrs["resumes"] = n
        entry.attrs["status"] = "running"
        run = cls(p, h5, compression)
        run.event("resume", "run file reopened" + (" after a crash" if recovered else ""),
                  t_s=float("nan"), resume=n, recovered_from_crash=int(recovered))
        return run

    # ---- SWMR / structure windows ---------------------------------------------------
    def _ensure_swmr(self) -> None:
        if not self._swmr:
            self._h5.flush()
            self._h5.swmr_mode = True
            self._swmr = True

    @contextmanager
    def _structure(self) -> Iterator[h5py.File]:
        self._check_open()
        if self._swmr:  # SWMR allows no new objects: close cleanly, reopen, change
            for a in list(self._live):
                a.flush()
            self._h5.close()
            self._h5 = self._open(self.path, "r+")
            self._gen += 1
            self._swmr = False
        yield self._h5
        # On disk before the caller goes on: the journal may next say "unit done", and
        # a kill then must find the unit's status in the file (readable once its writer
        # flag is cleared, as `open_run` and `reopen` do).
        self._h5.flush()

    def _check_open(self) -> None:
        if self.closed:
            raise StorageError(f"{self.path} is closed")

    # ---- writing -------------------------------------------------------------------
    def unit(self, unit_id: str, params: Mapping[str, Any], *,
             label: str = "", index: int | None = None) -> UnitWriter:
        """A new attempt group of unit `unit_id` with its parameters as attributes."""
        with self._structure() as h5:
            units = h5[f"{self.ENTRY}/units"]
            name = _safe_name(unit_id)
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
                g.attrs[f"param_{k}"] = _attr(v)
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
        for a in list(self._live):
            a.flush()
        self._ensure_swmr()
        self._h5.flush()
        self._last_flush = time.monotonic()
        self.flushes += 1

    def maybe_flush(self) -> None:
        """Flush when at least FLUSH_INTERVAL_S of wall time passed since the last."""
        if time.monotonic() - self._last_flush >= FLUSH_INTERVAL_S:
            self.flush()

    def close(self, status: str, reason: str, counts: Mapping[str, int]) -> None:
        """Record the exit status, reason and counts, and close the file cleanly."""
        self._check_open()
        for a in list(self._live):
            a.close()
        with self._structure() as h5:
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
        self._h5.close()
        self.closed = True


_EVENT_FIELDS = ("kind", "message", "t_s", "wall_time", "unit_id", "data")


def _text(group: h5py.Group, key: str, text: str, **attrs: Any) -> None:
    note = group.create_group(key)
    note.attrs["NX_class"] = "NXnote"
    note.attrs["type"] = attrs.pop("type", "text/plain")
    note.create_dataset("data", data=text, dtype=STR).attrs["units"] = ""
    for k, v in attrs.items():
        note.attrs[k] = _attr(v)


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
        e.attrs[k] = _attr(v)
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
        g = inst.create_group(_safe_name(role))
        g.attrs["NX_class"] = "NXcollection"
        for k, v in ident.items():
            g.attrs[k] = _attr(v)
    cal = inst.create_group("calibrations")
    cal.attrs["NX_class"] = "NXcollection"
    for k, v in meta.calibrations.items():
        cal.attrs[k] = json.dumps(v, default=str, sort_keys=True)
    plan = e.create_group("plan")
    plan.attrs["NX_class"] = "NXcollection"
    plan.attrs["seed"] = _attr(meta.seed)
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
        _create_dataset(ev, f, units="s" if f == "t_s" else "",
                        dtype="f8" if f == "t_s" else f"S{EVENT_WIDTHS[f]}", chunk=256,
                        compression=meta.compression)
