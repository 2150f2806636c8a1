"""DAQ blocks -> stored channels of a unit, by the recording policy of each channel.

Every reduction is exact whatever the block boundaries: a stream's sample i always falls
in interval i // m (m hardware samples per stored value), and the samples of an
unfinished interval are carried to the next block.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from rig.acquisition.policy import auto_record, check_policy
from rig.errors import RigError
from rig.storage import ChannelWriter, TableWriter, UnitWriter
from rig.storage.schema import (
    MAX_SUFFIX,
    MIN_SUFFIX,
    ROLE_UNITS,
    SNAPSHOTS_SUFFIX,
    STATS_SUFFIX,
    Channel,
    Kind,
    SnapshotsTable,
    StatsTable,
    channel_name,
)

#: SI units of the DAQ's calibrated channels
CHANNEL_UNITS = ROLE_UNITS


class AcquisitionError(RigError):
    """Blocks do not fit the recording policies (a missing sensor, a gap in time)."""


def block_samples(block: Any, name: str) -> np.ndarray | None:
    """The samples of sensor `name` in a drivers.daq Block (accel as m/s^2)."""
    if name == "accel":
        acc = block.accel
        return None if acc is None else acc.values
    return getattr(block, name)


@dataclass
class Reduced:
    """Reductions of whole intervals: first interval index, then per interval values."""

    first: int
    mean: np.ndarray
    rms: np.ndarray
    min: np.ndarray
    max: np.ndarray
    n: np.ndarray


class Intervals:
    """Mean, rms, min and max over consecutive intervals of m samples of a stream fed in
    arbitrary pieces; the result does not depend on how the stream was cut."""

    def __init__(self, m: int) -> None:
        if m < 1:
            raise ValueError("an interval holds at least one sample")
        self.m = m
        self._rem = np.empty(0)
        self._k = 0  # index of the next interval

    def _reduce(self, x: np.ndarray, rows: int, cols: int) -> Reduced:
        if rows == 0 or cols == 0:
            e = np.empty(0)
            return Reduced(self._k, e, e, e, e, np.empty(0, dtype="i8"))
        r = x[: rows * cols].reshape(rows, cols)
        out = Reduced(self._k, r.sum(axis=1) / cols,
                      np.sqrt(np.einsum("ij,ij->i", r, r) / cols), r.min(axis=1),
                      r.max(axis=1), np.full(rows, cols, dtype="i8"))
        self._k += rows
        return out

    def feed(self, x: np.ndarray) -> Reduced:
        x = np.asarray(x, dtype="f8")
        if len(self._rem):
            x = np.concatenate((self._rem, x))
        rows = len(x) // self.m
        out = self._reduce(x, rows, self.m)
        self._rem = x[rows * self.m :].copy()
        return out

    def finish(self) -> Reduced:
        """The unfinished last interval (n < m samples), or nothing."""
        x, self._rem = self._rem, np.empty(0)
        return self._reduce(x, 1 if len(x) else 0, len(x))


class _Sink:
    """One channel under one policy."""

    def __init__(self, rec: Recorder, name: str, rate: float) -> None:
        self.rec, self.name, self.rate = rec, name, rate
        self.base = channel_name(rec.prefix, name)
        self.units = CHANNEL_UNITS.get(name, "")
        self.t0: float | None = None
        self.k0 = 0
        self.n_in = 0  # hardware samples consumed

    def index_at(self, start_s: float) -> int:
        """Index, on the DAQ's clock, of this channel's first sample in a block starting
        at start_s: the samples taken before it (the drivers' convention; the pacing
        channel's start is an exact multiple of its period)."""
        return math.floor(start_s * self.rate + 1e-6)

    def start(self, start_s: float) -> None:
        self.k0 = self.index_at(start_s)
        self.t0 = self.k0 / self.rate  # time of the first stored sample

    def check_contiguous(self, start_s: float) -> None:
        # one sample of slack: another DAQ may round where ours floors
        k, expected = self.index_at(start_s), self.k0 + self.n_in
        if abs(k - expected) > 1:
            raise AcquisitionError(
                f"{self.base}: block starts at {start_s:.6f} s (sample {k}), sample "
                f"{expected} expected; a continuous policy needs contiguous blocks (start a "
                "new Recorder after a pause)")

    def feed(self, start_s: float, x: np.ndarray) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Store what is left."""


class _Raw(_Sink):
    def start(self, start_s: float) -> None:
        super().start(start_s)
        t0 = self.t0
        self.ch = self.rec.unit.channel(self.base, self.units, rate_hz=self.rate, t0_s=t0,
                                        kind=Kind.RAW,
                                        **{Channel.HARDWARE_RATE_HZ: self.rate})

    def feed(self, start_s: float, x: np.ndarray) -> None:
        self.check_contiguous(start_s)
        self.ch.append(x)
        self.n_in += len(x)


class _Decimate(_Sink):
    def __init__(self, rec: Recorder, name: str, rate: float, m: int,
                 requested_hz: float) -> None:
        super().__init__(rec, name, rate)
        self.m, self.requested = m, requested_hz
        self.iv = Intervals(m)

    def start(self, start_s: float) -> None:
        super().start(start_s)
        t0 = self.t0
        u, r = self.rec.unit, self.rate / self.m
        attrs = {Channel.DECIMATION: self.m, Channel.HARDWARE_RATE_HZ: self.rate,
                 Channel.REQUESTED_RATE_HZ: self.requested,
                 Channel.INTERVAL_S: self.m / self.rate,
                 Channel.TIME_REFERENCE: "interval start"}
        self.ch: dict[str, ChannelWriter] = {
            "mean": u.channel(self.base, self.units, rate_hz=r, t0_s=t0, kind=Kind.MEAN,
                              **attrs),
            "min": u.channel(self.base + MIN_SUFFIX, self.units, rate_hz=r, t0_s=t0,
                             kind=Kind.MIN, **attrs),
            "max": u.channel(self.base + MAX_SUFFIX, self.units, rate_hz=r, t0_s=t0,
                             kind=Kind.MAX, **attrs),
        }

    def _store(self, red: Reduced) -> None:
        if len(red.n):
            self.ch["mean"].append(red.mean)
            self.ch["min"].append(red.min)
            self.ch["max"].append(red.max)

    def feed(self, start_s: float, x: np.ndarray) -> None:
        self.check_contiguous(start_s)
        self._store(self.iv.feed(x))
        self.n_in += len(x)

    def close(self) -> None:
        if self.t0 is None:
            return
        red = self.iv.finish()
        self._store(red)
        self.ch["mean"].set_attrs(
            **{Channel.LAST_INTERVAL_N: int(red.n[0]) if len(red.n) else self.m})


class _Stats(_Sink):
    FIELDS = tuple(StatsTable.fields())

    def __init__(self, rec: Recorder, name: str, rate: float, m: int,
                 interval_s: float) -> None:
        super().__init__(rec, name, rate)
        self.m, self.interval = m, interval_s
        self.iv = Intervals(m)

    def start(self, start_s: float) -> None:
        super().start(start_s)
        t0 = self.t0
        st = StatsTable
        fields: dict[str, str] = {st.T: st.T.units, st.MEAN: self.units,
                                  st.RMS: self.units, st.MIN: self.units,
                                  st.MAX: self.units, st.N: st.N.units}
        self.tab: TableWriter = self.rec.unit.table(
            self.base + STATS_SUFFIX, fields, dtypes={st.N: st.N.dtype},
            **{st.T0_S: t0, st.HARDWARE_RATE_HZ: self.rate,
               st.INTERVAL_S: self.m / self.rate, st.REQUESTED_INTERVAL_S: self.interval,
               st.SAMPLES_PER_INTERVAL: self.m, st.TIME_REFERENCE: "interval start"})

    def _store(self, red: Reduced) -> None:
        if len(red.n):
            assert self.t0 is not None
            k = red.first + np.arange(len(red.n))
            st = StatsTable
            self.tab.append(**{st.T: self.t0 + k * (self.m / self.rate), st.MEAN: red.mean,
                               st.RMS: red.rms, st.MIN: red.min, st.MAX: red.max,
                               st.N: red.n})

    def feed(self, start_s: float, x: np.ndarray) -> None:
        self.check_contiguous(start_s)
        self._store(self.iv.feed(x))
        self.n_in += len(x)

    def close(self) -> None:
        if self.t0 is not None:
            self._store(self.iv.finish())


class _Snapshot(_Sink):
    """Segments of n_len samples every n_every samples of the hardware clock, counted
    from the recorder's first block; blocks may skip the time between snapshots."""

    def __init__(self, rec: Recorder, name: str, rate: float, every_s: float,
                 length_s: float) -> None:
        super().__init__(rec, name, rate)
        self.n_every = max(1, round(every_s * rate))
        self.n_len = min(self.n_every, max(1, round(length_s * rate)))
        self.every_s, self.length_s = every_s, length_s
        self.seg: int | None = None  # index of the open segment
        self.seg_t = 0.0
        self.seg_first = 0
        self.seg_n = 0
        self.seg_ss = 0.0
        self.stored = 0

    def start(self, start_s: float) -> None:
        super().start(start_s)
        t0 = self.t0
        u = self.rec.unit
        every, length = self.n_every / self.rate, self.n_len / self.rate
        self.ch = u.channel(self.base, self.units, rate_hz=self.rate, t0_s=t0,
                            kind=Kind.SNAPSHOT,
                            **{Channel.SEGMENTS: self.base + SNAPSHOTS_SUFFIX,
                               Channel.EVERY_S: every, Channel.LENGTH_S: length,
                               Channel.HARDWARE_RATE_HZ: self.rate})
        sn = SnapshotsTable
        self.tab = u.table(self.base + SNAPSHOTS_SUFFIX,
                           {sn.T_S: sn.T_S.units, sn.INDEX: "", sn.N: "", sn.RMS: self.units},
                           dtypes={sn.INDEX: sn.INDEX.dtype, sn.N: sn.N.dtype},
                           **{sn.DATA: self.base, sn.EVERY_S: every, sn.LENGTH_S: length})

    def _end_segment(self) -> None:
        if self.seg is not None and self.seg_n:
            sn = SnapshotsTable
            self.tab.append(**{sn.T_S: self.seg_t, sn.INDEX: self.seg_first, sn.N: self.seg_n,
                               sn.RMS: float(np.sqrt(self.seg_ss / self.seg_n))})
        self.seg = None

    def feed(self, start_s: float, x: np.ndarray) -> None:
        assert self.t0 is not None
        g0 = self.index_at(start_s) - self.k0
        n = len(x)
        if self.seg is not None and g0 >= (self.seg + 1) * self.n_every:
            self._end_segment()
        if n == 0:
            return
        # The snapshot samples are whole runs [s e, s e + L) of the sample count: slice
        # them out, no per-sample index arrays.
        e, length = self.n_every, self.n_len
        runs = [(s, max(g0, s * e), min(g0 + n, s * e + length))
                for s in range(g0 // e, (g0 + n - 1) // e + 1)]
        runs = [r for r in runs if r[2] > r[1]]
        if not runs:
            return
        for s, lo, hi in runs:
            if s != self.seg:
                self._end_segment()
                self.seg, self.seg_t = s, (self.k0 + lo) / self.rate
                self.seg_first, self.seg_n, self.seg_ss = self.stored, 0, 0.0
            v = np.asarray(x[lo - g0:hi - g0], dtype="f8")
            self.ch.append(v)
            self.stored += len(v)
            self.seg_n += len(v)
            # einsum, not np.dot: BLAS's threads cost ~1 ms per call on a busy machine.
            self.seg_ss += float(np.einsum("i,i->", v, v))
            if self.seg_n >= self.n_len:
                self._end_segment()
        self.n_in += n

    def close(self) -> None:
        self._end_segment()


class Recorder:
    """Per step: the recording policy of each channel -> datasets of a UnitWriter.

    `policies` maps channel ("force", "lid", "accel") to a Record; `rates` gives the
    hardware S/s per channel; `velocity_m_s` resolves "auto"; `prefix` names the step's
    datasets (e.g. "pull_" -> pull_force, pull_force_min ...). Datasets are created at
    the first block, whose start_s is their t0.
    """

    def __init__(self, unit: UnitWriter, policies: Mapping[str, Any],
                 rates: Mapping[str, float], *, velocity_m_s: float | None = None,
                 prefix: str = "") -> None:
        self.unit = unit
        self.prefix = prefix
        self.velocity_m_s = velocity_m_s
        self._sinks: list[_Sink] = []
        self._started = False
        self.closed = False
        for name, rec in policies.items():
            check_policy(name, rec)
            if rec.mode == "off":
                continue
            if name not in rates:
                raise AcquisitionError(f"record {name}: no hardware rate for this sensor")
            self._sinks.append(self._sink(name, rec, float(rates[name])))

    def _sink(self, name: str, rec: Any, rate: float) -> _Sink:
        mode = rec.mode
        if mode == "auto":
            rec = auto_record(self.velocity_m_s, rate)
            mode = rec.mode
        if mode in ("raw", "decimate"):
            want = rec.rate_hz if rec.rate_hz is not None else rate
            m = max(1, round(rate / want))
            if m == 1:
                return _Raw(self, name, rate)
            return _Decimate(self, name, rate, m, want)
        if mode == "stats":
            return _Stats(self, name, rate, max(1, round(rec.interval_s * rate)),
                          rec.interval_s)
        return _Snapshot(self, name, rate, rec.interval_s, rec.length_s)

    @property
    def channels(self) -> list[str]:
        """The channels being stored."""
        return [s.name for s in self._sinks]

    @property
    def raw_channels(self) -> frozenset[str]:
        """The channels stored sample for sample at the hardware rate."""
        return frozenset(s.name for s in self._sinks if isinstance(s, _Raw))

    def feed(self, block: Any) -> None:
        """Store one drivers.daq Block."""
        if self.closed:
            raise AcquisitionError("feed after close")
        if not self._started:
            for s in self._sinks:
                s.start(float(block.start_s))
            self._started = True
        for s in self._sinks:
            x = block_samples(block, s.name)
            if x is None:
                raise AcquisitionError(f"the block has no {s.name} samples but the step "
                                       f"records {s.name}: acquire needed_roles(policies)")
            s.feed(float(block.start_s), x)

    def close(self) -> None:
        """Store the unfinished intervals and segments (the unit stays open)."""
        if self.closed:
            return
        for s in self._sinks:
            s.close()
        self.closed = True
