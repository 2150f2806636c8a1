"""The DAQ benchmark's entry point runs and writes its figures (tiny workload)."""

from __future__ import annotations

import json

from simulators.bench.daq import main


def test_bench_daq_writes_a_table_and_json(tmp_path, capsys):
    out = tmp_path / "daq.json"
    assert main(["--blocks", "100,1000", "--seconds", "0", "--server", "thread",
                 "--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert [r["block"] for r in figures["rows"]] == [100, 1000]
    assert all(r["samples_per_s"] > 0 and r["reads"] >= 3 for r in figures["rows"])
    assert "M samples/s" in capsys.readouterr().out
