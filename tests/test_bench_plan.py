"""`python -m rig.bench plan`: the bench's logic on the smallest settings (a tiny
two-level protocol, 2 campaigns per ensemble, 1 worker, a throughput pair of 2
campaigns). Its timings are never checked here: they are the benchmark's, by hand."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from rig.bench import plan as bench
from rig.bench.__main__ import BENCHMARKS
from rig.cli import main as rig_main

ROOT = Path(__file__).resolve().parents[1]

TINY = """\
protocol: tiny
rig: {rig}
seed: 11
steps:
  - prepare: {{vibration: 100 %, duration: 20 s}}
  - tare: {{duration: 1 s}}
  - sweep:
      over: {{vibration: [0 %, 100 %], velocity: [33 um/s, 100 um/s, 330 um/s]}}
      repeats: 2
      order: shuffled
      each:
        - pull: {{intruder: wire, distance: 10 mm, return: true, settle: 1 s}}
on_fault: {{link_lost: suspend, default: abort}}
"""


def test_within_and_targets_are_what_the_goal_says():
    assert bench.within(1.2, 1.0) and bench.within(0.8, 1.0)
    assert not bench.within(1.3, 1.0) and not bench.within(math.nan, 1.0)
    assert not bench.within(1.0, 0.0)
    fc = {"V*": {"relative": 0.0111, "sd": 9e-6}, "beta": {"relative": 0.2, "sd": 0.0087}}
    assert bench.targets_for(fc, "100 %") == ["V* [100 %]: 1.11 %",
                                              "beta [0 %, all velocities]: 0.0087"]


def test_the_bench_runs_end_to_end_on_the_smallest_settings(tmp_path, capsys):
    assert BENCHMARKS["plan"] == "rig.bench.plan"
    proto = tmp_path / "tiny.yaml"
    proto.write_text(TINY.format(rig=ROOT / "protocols" / "rigs" / "sim.yaml"))
    out = tmp_path / "bench"
    assert bench.main(["--quick", "--protocol", str(proto), "--throughput-protocol",
                       str(proto), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    result = json.loads((out / "plan-bench.json").read_text())
    assert (out / "plan-bench.png").stat().st_size > 10_000
    assert result["targets"][0].startswith("V* [100 %]: ")
    protos = result["protocols"]
    assert set(protos) == {"as written", "proposed"}
    # the proposal is a protocol rig validate accepts, and no dearer than the original
    assert rig_main(["validate", protos["proposed"]["protocol"], "--sim"]) == 0
    assert protos["proposed"]["rig_time_h"] <= protos["as written"]["rig_time_h"] + 1e-9
    for p in protos.values():
        assert p["ensemble"]["done"] == 2 and p["ensemble"]["n"] == 2
        for q in ("V*", "beta"):
            f, m = p["forecast"][q], p["measured"][q]
            assert f["sd"] > 0 and f["fitted"] == f["draws"] == 20
            assert m["n"] == 2 and m["sd"] > 0
            assert m["sd_uncertainty"] == pytest.approx(1 / math.sqrt(2))
            assert math.isfinite(m["truth"]) and m["bias"] == pytest.approx(
                m["mean"] - m["truth"])
            assert m["rms_error"] == pytest.approx(math.hypot(m["sd"], m["bias"]))
            assert p["forecast_within_25pct"][q] == bench.within(f["sd"], m["sd"])
    goal = result["goal"]
    assert goal["time_fraction"] == pytest.approx(
        protos["proposed"]["rig_time_h"] / protos["as written"]["rig_time_h"])
    t = result["throughput"]
    assert t["workers_1"]["done"] == t["workers_2"]["done"] == 2
    assert t["speedup"] == pytest.approx(t["workers_1"]["wall_s"] / t["workers_2"]["wall_s"])
    assert t["workers_1"]["campaigns_per_core_hour"] > 0
    assert "proposal / protocol rig time" in text and "throughput" in text


def test_the_targets_are_rounded_up_so_the_protocol_meets_its_own():
    from rig.bench.plan import round_up_3, targets_for

    assert [round_up_3(x) for x in (1.1201, 1.13, 0.0086383)] == ["1.13", "1.13", "0.00864"]
    fc = {"V*": {"relative": 0.0112011}, "beta": {"sd": 0.0086301}}
    assert targets_for(fc, "100 %") == ["V* [100 %]: 1.13 %",
                                        "beta [0 %, all velocities]: 0.00864"]
