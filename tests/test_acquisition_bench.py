"""The acquisition benchmark runs end to end and counts what it wrote."""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from rig.bench import acquisition as bench
from rig.storage.schema import (
    PULL_LID,
    STATS_SUFFIX,
    Entry,
    StatsTable,
    Units,
    attempt_name,
    channel_name,
    phase_prefix,
)


def test_run_once_counts_samples_and_writes_units(tmp_path: Path) -> None:
    pool = bench._signal(20.0)
    p = tmp_path / "b.h5"
    r = bench.run_once(p, "decimated", "lzf", 1.0, 1300.0, pool)
    assert r["units"] == 3  # 600 s units: 600 + 600 + 100
    with h5py.File(p, "r") as h5:
        units = h5[Units.PATH]
        stats = channel_name(phase_prefix("pull_stats"), "force") + STATS_SUFFIX
        n_force = sum(units[u][attempt_name(1)][stats][StatsTable.N][:].sum() for u in units)
        n_lid = sum(units[u][attempt_name(1)][PULL_LID].shape[0] for u in units)
        assert h5[Entry.PATH].attrs[Entry.STATUS] == "done"
    assert n_force + n_lid == r["samples"]
    assert n_force == round(r["rig_seconds"] * bench.FORCE_HZ)


def test_main_prints_the_table_and_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "a.json"
    assert bench.main(["--rig-seconds", "30", "--blocks", "1", "--compression", "lzf",
                       "--memory-hours", "0", "--out", str(out)]) == 0
    assert "M samples/s" in capsys.readouterr().out
    rows = json.loads(out.read_text())["rows"]
    assert [(r["mode"], r["compression"]) for r in rows] == [("raw", "lzf"),
                                                             ("decimated", "lzf")]
    assert all(r["samples_per_s"] > 0 for r in rows)
