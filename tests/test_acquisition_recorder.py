"""Recording policies: exact across block boundaries, consistent time bases, in a run file."""

from __future__ import annotations

import tempfile
from pathlib import Path

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.roles import Acceleration, Block
from rig.acquisition import (
    AcquisitionError,
    Intervals,
    Record,
    Recorder,
    auto_rate,
    auto_record,
    needed_roles,
)
from rig.errors import ConfigError
from rig.storage import RunFile, RunMeta
from rig.storage.schema import (
    MAX_SUFFIX,
    MIN_SUFFIX,
    SNAPSHOTS_SUFFIX,
    STATS_SUFFIX,
    UNITS,
    Channel,
    SnapshotsTable,
    StatsTable,
    attempt_path,
)

META = RunMeta(run_id="t", protocol_name="t", protocol_text="steps: []\n")


def cuts(draw_sizes: list[int], n: int) -> list[tuple[int, int]]:
    """Consecutive [a, b) pieces of range(n) of the drawn sizes (the last takes the rest)."""
    out, a = [], 0
    for s in draw_sizes:
        if a >= n:
            break
        out.append((a, min(n, a + s)))
        a += s
    if a < n:
        out.append((a, n))
    return out


def blocks(rate: float, t0: float, pieces: list[tuple[int, int]], **channels: np.ndarray):
    for a, b in pieces:
        kw = {}
        for name, x in channels.items():
            kw[name] = Acceleration(x[a:b]) if name == "accel" else x[a:b]
        yield Block(start_s=t0 + a / rate, duration_s=(b - a) / rate,
                    rates={k: rate for k in channels}, **kw)


def record(policies, rates, feed, *, velocity=None):
    """Run a Recorder over blocks into a fresh run file; returns the unit group's data."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "r.h5"
        run = RunFile.create(p, META)
        u = run.unit("u", {})
        rec = Recorder(u, policies, rates, velocity_m_s=velocity, prefix="s_")
        for b in feed:
            rec.feed(b)
        rec.close()
        u.end("done", {})
        run.close("done", "", {})
        out: dict[str, tuple[np.ndarray, dict]] = {}
        with h5py.File(p, "r") as h5:
            def visit(name: str, obj: object) -> None:
                if isinstance(obj, h5py.Dataset):
                    out[name] = (obj[:], dict(obj.attrs))
                else:
                    out[name] = (np.empty(0), dict(obj.attrs))  # type: ignore[attr-defined]
            h5[attempt_path("u", 1)].visititems(visit)
        return out


signals = st.integers(1, 3000).flatmap(
    lambda n: st.tuples(st.just(n), st.lists(st.integers(1, 700), max_size=30),
                        st.integers(0, 2**32 - 1)))


@settings(max_examples=60, deadline=None)
@given(signals, st.integers(1, 97))
def test_intervals_do_not_depend_on_block_splits(sig, m) -> None:
    n, sizes, seed = sig
    x = np.random.default_rng(seed).normal(size=n) * 1e-3 + 0.5
    whole = Intervals(m)
    w, wt = whole.feed(x), whole.finish()
    split = Intervals(m)
    parts = [split.feed(x[a:b]) for a, b in cuts(sizes, n)] + [split.finish()]
    for f in ("mean", "rms", "min", "max", "n"):
        got = np.concatenate([getattr(r, f) for r in parts])
        np.testing.assert_array_equal(got, np.concatenate([getattr(w, f), getattr(wt, f)]))
    full = n // m
    r = x[: full * m].reshape(full, m)
    np.testing.assert_allclose(w.mean, r.mean(axis=1), rtol=1e-14)
    np.testing.assert_allclose(w.rms, np.sqrt(np.mean(r**2, axis=1)), rtol=1e-14)
    np.testing.assert_array_equal(w.min, r.min(axis=1))
    np.testing.assert_array_equal(w.max, r.max(axis=1))
    if n % m:
        np.testing.assert_allclose(wt.mean, [x[full * m :].mean()], rtol=1e-14)
        assert wt.n.tolist() == [n % m]
    else:
        assert len(wt.n) == 0


@settings(max_examples=25, deadline=None)
@given(signals, st.sampled_from([1.0, 10.0, 33.3, 100.0]), st.integers(0, 10**7))
def test_decimate_in_run_file_equals_whole_signal(sig, out_hz, k0) -> None:
    n, sizes, seed = sig
    rate = 1612.9
    t0 = k0 / rate  # blocks of the pacing channel start on its sample clock
    x = np.random.default_rng(seed).normal(size=n)
    got = record({"force": Record("decimate", rate_hz=out_hz)}, {"force": rate},
                 blocks(rate, t0, cuts(sizes, n), force=x))
    m = round(rate / out_hz)
    k = -(-n // m)
    mean, attrs = got["s_force"]
    assert attrs[Channel.RATE_HZ] == pytest.approx(rate / m, rel=1e-15)
    assert attrs[Channel.T0_S] == pytest.approx(t0, abs=1e-9)
    assert attrs[Channel.DECIMATION] == m and attrs[UNITS] == "N"
    assert attrs[Channel.LAST_INTERVAL_N] == (n % m or m)
    assert len(mean) == k
    pad = np.full(k * m, np.nan)
    pad[:n] = x
    r = pad.reshape(k, m)
    np.testing.assert_allclose(mean, np.nanmean(r, axis=1), rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(got["s_force" + MIN_SUFFIX][0], np.nanmin(r, axis=1))
    np.testing.assert_array_equal(got["s_force" + MAX_SUFFIX][0], np.nanmax(r, axis=1))


@settings(max_examples=25, deadline=None)
@given(signals, st.sampled_from([0.01, 0.1, 1.0, 0.37]))
def test_stats_rows_equal_numpy_on_the_whole(sig, interval) -> None:
    n, sizes, seed = sig
    rate, t0 = 1000.0, 5.0
    x = np.random.default_rng(seed).normal(size=n) + 2.0
    got = record({"lid": Record("stats", interval_s=interval)}, {"lid": rate},
                 blocks(rate, t0, cuts(sizes, n), lid=x))
    m = round(interval * rate)
    col = {f: got[f"s_lid{STATS_SUFFIX}/{f}"][0] for f in StatsTable.fields()}
    starts = np.arange(0, n, m)
    assert col[StatsTable.N].tolist() == [min(m, n - s) for s in starts]
    np.testing.assert_allclose(col[StatsTable.T], t0 + starts / rate, rtol=1e-15)
    for i, s in enumerate(starts):
        seg = x[s : s + m]
        assert col[StatsTable.MEAN][i] == pytest.approx(seg.mean(), rel=1e-12)
        assert col[StatsTable.RMS][i] == pytest.approx(np.sqrt(np.mean(seg**2)), rel=1e-12)
        assert col[StatsTable.MIN][i] == seg.min() and col[StatsTable.MAX][i] == seg.max()
    assert got[f"s_lid{STATS_SUFFIX}/{StatsTable.MEAN}"][1][UNITS] == "m"


def test_raw_keeps_the_hardware_time_base_and_refuses_gaps() -> None:
    rate, n = 100.0, 1000
    x = np.arange(n, dtype="f8")
    got = record({"force": Record("raw"), "lid": Record("off")}, {"force": rate},
                 blocks(rate, 3.0, cuts([7, 130, 1, 400], n), force=x))
    data, attrs = got["s_force"]
    np.testing.assert_array_equal(data, x)
    assert attrs[Channel.T0_S] == 3.0 and attrs[Channel.RATE_HZ] == rate
    assert attrs[Channel.KIND] == "raw"
    assert "s_lid" not in got
    feed = list(blocks(rate, 0.0, [(0, 10), (20, 30)], force=x))
    with pytest.raises(AcquisitionError, match="contiguous"):
        record({"force": Record("raw")}, {"force": rate}, feed)


def test_a_slower_channel_keeps_its_own_clock_mid_stream() -> None:
    """Blocks cut as drivers.daq does: lid samples are those taken by each block's end,
    floor(t * 100 S/s); a step starting mid-acquisition stores lid from its own clock."""
    fr, lr = 1612.9, 100.0
    nf = 161 * 40
    ends = np.arange(1000, 1000 + nf + 1, 161)  # force sample counts at block edges
    force = np.arange(ends[-1], dtype="f8")
    n_lid = np.floor(ends / fr * lr + 1e-6).astype(int)
    lid = np.arange(n_lid[-1], dtype="f8")
    feed = [Block(start_s=a / fr, duration_s=(b - a) / fr, rates={"force": fr, "lid": lr},
                  force=force[a:b], lid=lid[la:lb])
            for a, b, la, lb in zip(ends[:-1], ends[1:], n_lid[:-1], n_lid[1:], strict=True)]
    got = record({"force": Record("raw"), "lid": Record("raw")}, {"force": fr, "lid": lr},
                 feed)
    np.testing.assert_array_equal(got["s_lid"][0], lid[n_lid[0]:])
    assert got["s_lid"][1][Channel.T0_S] == pytest.approx(n_lid[0] / lr, abs=1e-12)
    assert got["s_force"][1][Channel.T0_S] == pytest.approx(1000 / fr, abs=1e-12)


def test_snapshots_store_segments_with_start_time_and_rms() -> None:
    rate, every, length = 1000.0, 2.0, 0.25
    n = int(9.1 * rate)
    x = np.random.default_rng(0).normal(size=n)
    # the engine acquires only around the snapshots: blocks cover [k*2 - 0.1, k*2 + 0.3) s
    pieces = [(max(0, int((k * every - 0.1) * rate)), int((k * every + 0.3) * rate))
              for k in range(5)]
    pieces = [(a, min(b, n)) for a, b in pieces]
    feed = [blk for a, b in pieces
            for blk in blocks(rate, 100.0, [(i, min(i + 37, b)) for i in range(a, b, 37)],
                              accel=x)]
    got = record({"accel": Record("snapshot", interval_s=every, length_s=length)},
                 {"accel": rate}, feed)
    t0 = 100.0  # first block: t = 100 s is the reference of the snapshot clock
    seg = {f: got[f"s_accel{SNAPSHOTS_SUFFIX}/{f}"][0] for f in SnapshotsTable.fields()}
    data = got["s_accel"][0]
    n_len = int(length * rate)
    assert seg[SnapshotsTable.N].tolist() == [n_len] * 5
    np.testing.assert_allclose(seg[SnapshotsTable.T_S], t0 + np.arange(5) * every, rtol=0,
                               atol=1e-9)
    assert seg[SnapshotsTable.INDEX].tolist() == [k * n_len for k in range(5)]
    for k in range(5):
        ref = x[int(k * every * rate) : int(k * every * rate) + n_len]
        np.testing.assert_array_equal(data[k * n_len : (k + 1) * n_len], ref)
        assert seg[SnapshotsTable.RMS][k] == pytest.approx(np.sqrt(np.mean(ref**2)), rel=1e-12)
    assert got["s_accel"][1][UNITS] == "m/s^2"


def test_auto_is_one_sample_per_micrometre_clamped() -> None:
    hw = 1612.9
    assert auto_rate(1e-6, hw) == pytest.approx(1.0)
    assert auto_rate(33e-6, hw) == pytest.approx(33.0)
    assert auto_rate(1e-7, hw) == 1.0
    assert auto_rate(None, hw) == 1.0
    assert auto_rate(5e-3, hw) == hw
    assert auto_record(5e-3, hw) == Record("raw")
    assert auto_record(1e-5, hw) == Record("decimate", rate_hz=pytest.approx(10.0))
    # a pull at 10 um/s: 10 S/s of force means, mins and maxes
    n = 16129
    x = np.random.default_rng(1).normal(size=n)
    got = record({"force": Record("auto")}, {"force": hw},
                 blocks(hw, 0.0, cuts([1613] * 10, n), force=x), velocity=1e-5)
    assert got["s_force"][1][Channel.RATE_HZ] == pytest.approx(hw / round(hw / 10.0))


@given(st.floats(0, 1), st.floats(0, 1), st.floats(1.0, 1e5))
def test_auto_rate_is_monotone_and_bounded(v1, v2, hw) -> None:
    a, b = sorted((v1, v2))
    ra, rb = auto_rate(a, hw), auto_rate(b, hw)
    assert 1.0 <= ra <= rb <= hw


def test_policies_are_checked_and_roles_derived() -> None:
    pol = {"force": Record("auto"), "lid": Record("off"),
           "accel": Record("snapshot", interval_s=60.0, length_s=1.0)}
    assert needed_roles(pol) == {"force", "accel"}
    with tempfile.TemporaryDirectory() as d:
        run = RunFile.create(Path(d) / "r.h5", META)
        u = run.unit("u", {})
        for bad in (Record("decimate"), Record("stats"), Record("snapshot", interval_s=1.0),
                    Record("snapshot", interval_s=1.0, length_s=2.0), Record("loud")):
            with pytest.raises(ConfigError):
                Recorder(u, {"force": bad}, {"force": 100.0})  # type: ignore[arg-type]
        with pytest.raises(AcquisitionError, match="no hardware rate"):
            Recorder(u, {"lid": Record("raw")}, {"force": 100.0})
        rec = Recorder(u, {"lid": Record("raw")}, {"lid": 100.0})
        with pytest.raises(AcquisitionError, match="no lid samples"):
            rec.feed(Block(start_s=0.0, duration_s=1.0, rates={"force": 100.0},
                           force=np.zeros(100)))
        run.close("done", "", {})


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.lists(st.integers(1, 90), min_size=1,
                                                        max_size=25),
       st.lists(st.integers(0, 60), max_size=25))
def test_snapshot_segments_match_a_per_sample_selection(every, length, sizes, gaps) -> None:
    # Blocks of any length, some separated by skipped samples: the stored samples are
    # exactly those whose count from the first block is within length of a multiple of
    # every, grouped by segment, whatever the blocks.
    rate = 100.0
    length = min(length, every)
    pieces, a = [], 0
    for k, s in enumerate(sizes):
        pieces.append((a, a + s))
        a += s + (gaps[k] if k < len(gaps) else 0)
    x = np.random.default_rng(len(sizes)).normal(size=a)
    got = record({"accel": Record("snapshot", interval_s=every / rate, length_s=length / rate)},
                 {"accel": rate}, blocks(rate, 5.0, pieces, accel=x))
    g = np.concatenate([np.arange(p, q) for p, q in pieces])
    g = g[g % every < length]
    if len(g) == 0:
        assert "s_accel" not in got or len(got["s_accel"][0]) == 0
        return
    np.testing.assert_array_equal(got["s_accel"][0], x[g])
    seg = g // every
    starts = np.flatnonzero(np.r_[True, np.diff(seg) != 0])
    table = {f: got[f"s_accel{SNAPSHOTS_SUFFIX}/{f}"][0] for f in SnapshotsTable.fields()}
    np.testing.assert_array_equal(table[SnapshotsTable.INDEX], starts)
    np.testing.assert_array_equal(table[SnapshotsTable.N], np.diff(np.r_[starts, len(g)]))
    np.testing.assert_allclose(table[SnapshotsTable.T_S], 5.0 + g[starts] / rate, rtol=0, atol=1e-9)
