"""The appendable datasets of a run file: channels and tables, buffered in memory and
written one whole chunk at a time.

Samples are buffered per dataset and written one whole chunk at a time, plus the partial
chunk at each flush, so a `kill -9` loses at most what was appended since the last
flush. A whole chunk that the filter would not shrink (sensor noise: deflate-1 saves ~4 %
on accelerometer snapshots at ~200 ns a sample) is written as it is with the filter
masked off in the chunk index (HDF5's direct chunk write), which every HDF5 reader
decodes. Every write goes through the run file's guard (`RunFile._io`): a full disk is a
DiskFull, never a crash.
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from rig.errors import StorageError
from rig.storage.schema import UNITS, safe_name

if TYPE_CHECKING:
    from rig.storage.runfile import RunFile

#: Compression filters a run file may use; "gzip1" is the default: deflate is in every
#: HDF5 library, so h5dump, HDFView and other viewers read the data, which they cannot
#: do for h5py's own lzf filter (see docs/run-file.md
#: and `python -m rig.bench acquisition` for the measured trade-off).
COMPRESSION: dict[str, dict[str, Any]] = {
    "lzf": {"compression": "lzf"},
    "gzip1": {"compression": "gzip", "compression_opts": 1},
    "none": {},
}


def fixed_text(values: Any, width: int) -> np.ndarray:
    """Strings as UTF-8 bytes of at most `width` bytes each (cut, never mis-encoded)."""
    out = []
    for v in np.atleast_1d(np.asarray(values, dtype=object)):
        b = v if isinstance(v, bytes) else str(v).encode()
        out.append(b[:width].decode("utf-8", "ignore").encode())
    return np.array(out, dtype=f"S{width}")


def attr_value(value: Any) -> Any:
    """An attribute value h5py stores natively; anything else as JSON text."""
    if value is None:
        return "none"
    if isinstance(value, str):
        return str(value)  # a schema name is a str subclass, which h5py cannot store
    if isinstance(value, bool | int | float | str | np.integer | np.floating):
        return value
    return json.dumps(value, default=str, sort_keys=True)


def chunk_length(rate_hz: float | None, itemsize: int = 8) -> int:
    """Samples per chunk: about 10 s of data, a power of two, 256 .. 64 Ki samples and at
    most 512 KiB, so a flush rewrites little and a long run has few chunks."""
    if rate_hz is None:
        n = 1024
    else:
        n = 1 << max(8, int(np.ceil(np.log2(max(rate_hz * 10.0, 1.0)))))
    return int(min(n, 65536, max(256, (512 * 1024) // itemsize)))


class Appendable:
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
        run._all.add(self)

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

    def handle(self) -> h5py.Dataset | None:
        """The h5py dataset this writer holds, if any (for `diskfull.abandon`)."""
        return self._ds

    def _write(self, start: int, data: np.ndarray) -> None:
        with self._run._io(f"appending to {self.path}"):
            self._write_now(start, data)

    def _write_now(self, start: int, data: np.ndarray) -> None:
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


def create_dataset(group: h5py.Group, name: str, *, units: str, dtype: Any, chunk: int,
                    compression: str, **attrs: Any) -> h5py.Dataset:
    opts = COMPRESSION[compression] if np.dtype(dtype).kind != "O" else {}
    ds = group.create_dataset(safe_name(name), shape=(0,), maxshape=(None,), dtype=dtype,
                              chunks=(chunk,), shuffle=False, **opts)
    ds.attrs[UNITS] = units
    for k, v in attrs.items():
        ds.attrs[k] = attr_value(v)
    return ds


class ChannelWriter:
    """One channel: samples at `rate_hz` from `t0_s`, or irregular with timestamps."""

    def __init__(self, run: RunFile, path: str, time_path: str | None) -> None:
        self._run = run
        self._data = Appendable(run, path)
        self._time = Appendable(run, time_path) if time_path else None
        self.path = path

    def set_attrs(self, **attrs: Any) -> None:
        """Attributes of the channel's dataset (a structure change: not per block)."""
        with self._run._structure(grow=False) as h5:
            for k, v in attrs.items():
                h5[self.path].attrs[k] = attr_value(v)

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
        self._cols = {f: Appendable(run, f"{path}/{f}") for f in fields}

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
