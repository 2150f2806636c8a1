"""Run file layout, metadata at open and close, attempts, events, journal, superblock."""

from __future__ import annotations

import hashlib
import json
import os
import struct
from pathlib import Path

import h5py
import numpy as np
import pytest

import rig
from rig.storage import Journal, RunFile, RunMeta, StorageError
from rig.storage.runfile import FLUSH_INTERVAL_S, chunk_length
from rig.storage.schema import (
    NX_CLASS,
    TIME_SUFFIX,
    UNITS,
    Attempt,
    Calibrations,
    Channel,
    Entry,
    Events,
    Exit,
    Instrument,
    Plan,
    Protocol,
    RigConfig,
    Root,
    Software,
    Summary,
    attempt_name,
    attempt_path,
    unit_path,
)
from rig.storage.superblock import SuperblockError, clear_status, lookup3, status_flags

PROTOCOL = "protocol: demo\nsteps:\n  - tare: {}\n"


def meta(**kw: object) -> RunMeta:
    base = dict(run_id="run-1", protocol_name="demo", protocol_text=PROTOCOL,
                protocol_path="protocols/demo.yaml", rig_config_text="daq: {}\n",
                rig_config_path="rigs/sim.yaml",
                calibrations={"lid": {"slope_m_per_v": 1e-3, "offset_m": 0.0}},
                instruments={"generator": {"model": "33522B", "serial": "MY123"}},
                units=[{"id": "u000-tare", "index": 0, "label": "tare",
                        "params": {"duration_s": 1.0}}],
                seed=42, order="shuffled")
    base.update(kw)
    return RunMeta(**base)  # type: ignore[arg-type]


def test_layout_metadata_and_units_attrs(tmp_path: Path) -> None:
    p = tmp_path / "r.h5"
    run = RunFile.create(p, meta())
    u = run.unit("u000-tare", {"duration_s": 1.0, "intruder": "wire"}, label="tare", index=0)
    ch = u.channel("force", "N", rate_hz=1612.9, t0_s=12.5)
    irr = u.channel("temperature", "K", rate_hz=None, t0_s=0.0)
    tab = u.table("force_stats", {"t": "s", "mean": "N", "n": ""}, dtypes={"n": "i8"})
    ch.append(np.linspace(0, 1, 5000))
    irr.append(np.array([293.0, 294.0]), t_s=np.array([0.5, 7.25]))
    tab.append(t=np.array([0.0, 1.0]), mean=np.array([0.1, 0.2]), n=np.array([10, 10]))
    run.event("trip", "force over limit", t_s=3.0, unit_id="u000-tare", force_n=2.5)
    u.end("done", {"mean_force_n": 0.5})
    run.close("done", "all units done", {"done": 1, "skipped": 0})

    with h5py.File(p, "r") as h5:
        e = h5[Entry.PATH]
        assert h5.attrs[Root.DEFAULT] == Entry.basename()
        assert e.attrs[NX_CLASS] == Entry.NX_CLASS == "NXentry"
        assert h5[Protocol.at(Protocol.DATA)][()].decode() == PROTOCOL
        assert (h5[Protocol.PATH].attrs[Protocol.SHA256]
                == hashlib.sha256(PROTOCOL.encode()).hexdigest())
        assert h5[RigConfig.at(RigConfig.DATA)][()].decode() == "daq: {}\n"
        cal = json.loads(h5[Calibrations.PATH].attrs["lid"])
        assert cal["slope_m_per_v"] == 1e-3
        assert h5[Instrument.at("generator")].attrs["serial"] == "MY123"
        soft = h5[Software.PATH].attrs
        assert soft[Software.VERSION] == rig.__version__
        assert soft[Software.HOST] and soft[Software.PYTHON]
        assert [x.decode() for x in h5[Plan.at(Plan.UNIT_ID)][:]] == ["u000-tare"]
        assert h5[Plan.PATH].attrs[Plan.SEED] == 42
        assert e.attrs[Entry.STATUS] == "done" and e.attrs[Entry.REASON] == "all units done"
        assert h5[Exit.PATH].attrs[Exit.count("done")] == 1
        g = h5[attempt_path("u000-tare", 1)]
        assert g.attrs[NX_CLASS] == Attempt.NX_CLASS == "NXsubentry"
        assert g.attrs[Attempt.param("intruder")] == "wire"
        assert g.attrs[Attempt.STATUS] == "done"
        assert g.attrs[Summary.attr("mean_force_n")] == 0.5
        f = g["force"]
        np.testing.assert_array_equal(f[:], np.linspace(0, 1, 5000))
        assert f.attrs[Channel.T0_S] == 12.5 and f.attrs[Channel.RATE_HZ] == 1612.9
        # deflate by default: every HDF5 reader has it (h5py's lzf needs h5py)
        assert f.compression == "gzip" and f.compression_opts == 1
        assert f.chunks[0] == chunk_length(1612.9)
        assert f.maxshape == (None,)
        np.testing.assert_array_equal(g["temperature" + TIME_SUFFIX][:], [0.5, 7.25])
        assert g["temperature"].attrs[Channel.TIME] == "temperature" + TIME_SUFFIX
        np.testing.assert_array_equal(g["force_stats/n"][:], [10, 10])
        ev = h5[Events.PATH]
        assert ev[Events.KIND_FIELD][0].decode() == "trip" and ev[Events.T_S][0] == 3.0
        assert json.loads(ev[Events.DATA][0]) == {"force_n": 2.5}
        assert ev[Events.WALL_TIME][0].decode().startswith("20")

        missing: list[str] = []

        def visit(name: str, obj: object) -> None:
            if isinstance(obj, h5py.Dataset) and UNITS not in obj.attrs:
                missing.append(name)
            if isinstance(obj, h5py.Group) and NX_CLASS not in obj.attrs:
                missing.append(name)

        h5.visititems(visit)
        assert missing == []


def test_lzf_choice_and_refusals(tmp_path: Path) -> None:
    p = tmp_path / "g.h5"
    run = RunFile.create(p, meta(compression="lzf"))
    run.unit("a", {}).channel("x", "m", rate_hz=10.0, t0_s=0.0).append(np.zeros(3))
    run.close("done", "", {})
    with h5py.File(p, "r") as h5:
        ds = h5[attempt_path("a", 1)]["x"]
        assert ds.compression == "lzf"
    with pytest.raises(StorageError, match="never overwritten"):
        RunFile.create(p, meta())
    with pytest.raises(StorageError, match="compression"):
        RunFile.create(tmp_path / "z.h5", meta(compression="zstd"))


def test_attempts_after_reopen_and_append_continues(tmp_path: Path) -> None:
    p = tmp_path / "r.h5"
    run = RunFile.create(p, meta())
    u = run.unit("u7", {"v": 1e-5})
    u.channel("force", "N", rate_hz=100.0, t0_s=0.0).append(np.arange(10.0))
    run.close("interrupted", "SIGINT", {"done": 0})
    run = RunFile.reopen(p)
    u2 = run.unit("u7", {"v": 1e-5})
    assert u2.attempt == 2 and u2.path == attempt_path("u7", 2)
    run.event("note", "second attempt", t_s=0.0)
    run.close("done", "", {"done": 1})
    with h5py.File(p, "r") as h5:
        assert list(h5[unit_path("u7")]) == [attempt_name(1), attempt_name(2)]
        assert [k.decode() for k in h5[Events.at(Events.KIND_FIELD)][:]] == ["resume", "note"]
        assert h5[Entry.PATH].attrs[Entry.RESUMES] == 1


def test_maybe_flush_follows_wall_time(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [100.0]
    monkeypatch.setattr("rig.storage.runfile.time.monotonic", lambda: clock[0])
    run = RunFile.create(tmp_path / "f.h5", meta())
    run.maybe_flush()
    assert run.flushes == 0
    clock[0] += FLUSH_INTERVAL_S
    run.maybe_flush()
    assert run.flushes == 1
    clock[0] += FLUSH_INTERVAL_S / 2
    run.maybe_flush()
    assert run.flushes == 1
    run.close("done", "", {})


def test_partial_chunks_written_at_flush_and_rewritten_when_full(tmp_path: Path) -> None:
    p = tmp_path / "c.h5"
    run = RunFile.create(p, meta())
    ch = run.unit("u", {}).channel("x", "m", rate_hz=10.0, t0_s=0.0)
    c = chunk_length(10.0)
    rng = np.random.default_rng(3)
    data = rng.normal(size=3 * c + 17)
    i = 0
    for n in rng.integers(1, c // 2, size=1000):
        if i >= len(data):
            break
        ch.append(data[i : i + n])
        i += n
        run.flush()
    run.close("done", "", {})
    with h5py.File(p, "r") as h5:
        np.testing.assert_array_equal(h5[attempt_path("u", 1)]["x"][:], data)


def test_journal_done_and_torn_last_line(tmp_path: Path) -> None:
    j = Journal(tmp_path / "run.journal")
    j.append({"event": "unit_start", "unit": "u1"})
    j.append({"event": "unit_done", "unit": "u1"})
    j.append({"event": "unit_skipped", "unit": "u2", "reason": "overload"})
    j.append({"event": "unit_start", "unit": "u3"})
    with open(j.path, "ab") as fh:
        fh.write(b'{"event": "unit_done", "unit": "u3"')  # torn by a crash
    j2 = Journal(j.path)
    assert j2.done() == {"u1", "u2"}
    assert len(j2.records()) == 4
    j2.append({"event": "unit_done", "unit": "u3"})
    assert Journal(j.path).done() == {"u1", "u2", "u3"}
    with open(j.path, "ab") as fh:
        fh.write(b"garbage\n")  # a garbled line that is not the last is an error
    j2.append({"event": "unit_done", "unit": "u4"})
    with pytest.raises(ValueError):
        j2.records()


def test_lookup3_matches_hdf5_superblock_checksums(tmp_path: Path) -> None:
    for i in range(3):
        p = tmp_path / f"s{i}.h5"
        with h5py.File(p, "w", libver="latest") as h5:
            h5.create_dataset("x", data=np.arange(i * 1000))
        raw = p.read_bytes()[:48]
        (stored,) = struct.unpack_from("<I", raw, 44)
        assert lookup3(raw[:44]) == stored  # HDF5's own checksum of its superblock
    # published lookup3 hashlittle test vectors
    assert lookup3(b"") == 0xDEADBEEF
    assert lookup3(b"Four score and seven years ago") == 0x17770551
    assert lookup3(b"Four score and seven years ago", 1) == 0xCD628161


def test_clear_status_refuses_other_files(tmp_path: Path) -> None:
    p = tmp_path / "not.h5"
    p.write_bytes(b"hello world" * 10)
    with pytest.raises(SuperblockError):
        status_flags(p)
    q = tmp_path / "ok.h5"
    with h5py.File(q, "w", libver="latest"):
        pass
    assert status_flags(q) == 0 and not clear_status(q)
    raw = bytearray(q.read_bytes())
    raw[20] ^= 0xFF  # corrupt a covered byte: checksum no longer matches
    q.write_bytes(bytes(raw))
    with pytest.raises(SuperblockError, match="checksum"):
        clear_status(q)
    assert os.path.getsize(q) == len(raw)


@pytest.mark.parametrize("compression", ["gzip1", "lzf"])
def test_incompressible_chunks_stored_unfiltered_and_read_by_any_reader(
        tmp_path: Path, compression: str) -> None:
    # Noise does not deflate: such whole chunks skip the filter (masked in the chunk
    # index), smooth data is still compressed; h5py, a live SWMR reader and h5dump (a
    # plain HDF5 1.10 tool) read both exactly.
    import shutil
    import subprocess

    p = tmp_path / "n.h5"
    run = RunFile.create(p, meta(compression=compression))
    u = run.unit("u", {})
    noise, smooth = u.channel("noise", "m/s^2", rate_hz=100.0, t0_s=0.0), \
        u.channel("smooth", "N", rate_hz=100.0, t0_s=0.0)
    c = chunk_length(100.0)
    rng = np.random.default_rng(5)
    a = rng.normal(size=3 * c + 5)
    b = np.round(np.sin(np.arange(3 * c + 5) * 1e-3), 3)  # quantised: it compresses
    for lo in range(0, len(a), c // 3 + 1):
        noise.append(a[lo:lo + c // 3 + 1])
        smooth.append(b[lo:lo + c // 3 + 1])
    run.flush()
    with h5py.File(p, "r", swmr=True, locking=False) as live:
        g = live[attempt_path("u", 1)]
        np.testing.assert_array_equal(g["noise"][:], a)
        np.testing.assert_array_equal(g["smooth"][:], b)
    run.close("done", "", {})
    with h5py.File(p, "r") as h5:
        g = h5[attempt_path("u", 1)]
        np.testing.assert_array_equal(g["noise"][:], a)
        np.testing.assert_array_equal(g["smooth"][:], b)
        masks = {name: [g[name].id.get_chunk_info(i).filter_mask
                        for i in range(g[name].id.get_num_chunks())] for name in g
                 if name in ("noise", "smooth")}
        sizes = [g["smooth"].id.get_chunk_info(i).size for i in range(3)]
    assert masks["noise"][:3] == [1, 1, 1]  # whole chunks of noise: unfiltered
    assert masks["smooth"] == [0] * len(masks["smooth"])
    assert max(sizes) < 0.5 * c * 8
    if compression == "gzip1" and shutil.which("h5dump"):
        raw = tmp_path / "noise.bin"  # the dataset's values as h5dump decodes them
        subprocess.run(["h5dump", "-d", attempt_path("u", 1) + "/noise", "-b", "LE", "-o",
                        str(raw), str(p)], capture_output=True, check=True)
        np.testing.assert_array_equal(np.fromfile(raw, dtype="<f8"), a)
