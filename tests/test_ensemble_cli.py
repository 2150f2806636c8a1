"""`rig sim ensemble` at the user's level: the command line, the files it writes, its
dask workers (a 2-process LocalCluster, and a scheduler given by address)."""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest

from rig.cli import main
from rig.ensemble.runner import HOOKS_ENV

# A short campaign: 12 pulls of 10 mm (3 velocities x 0 % and 100 % x 2 repeats), a
# 10 s preparation; 1-2 s a campaign on a warm worker.
PROTOCOL = """\
protocol: short
rig: rigs/sim.yaml
seed: 7
steps:
  - prepare: {vibration: 100 %, duration: 10 s, record: {lid: {stats: 1 s}}}
  - tare: {duration: 1 s}
  - sweep:
      over: {vibration: [0 %, 100 %], velocity: [33 um/s, 100 um/s, 330 um/s]}
      repeats: 2
      order: shuffled
      each:
        - pull: {intruder: wire, distance: 10 mm, return: true, settle: 1 s,
                 record: {force: auto, lid: auto, accel: 1 s every 30 s}}
on_fault: {link_lost: suspend, overload: skip_unit, default: abort}
"""


def _protocol(tmp: Path) -> Path:
    from rig.protocol.rigload import SIM_RIG

    path = tmp / "short.yaml"
    path.write_text(PROTOCOL.replace("rigs/sim.yaml", str(SIM_RIG)), encoding="utf-8")
    return path


def _csv(path: Path) -> list[dict[str, str]]:
    import csv

    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """N = 4 on 2 worker processes; campaign 1's worker dies once (os._exit), campaign
    2 raises."""
    import os

    tmp = tmp_path_factory.mktemp("ens")
    proto = _protocol(tmp)
    out = tmp / "out"
    marker = tmp / "crashed.txt"
    os.environ[HOOKS_ENV] = json.dumps({"crash_once": {"key": "default-1",
                                                       "marker": str(marker)},
                                        "fail": ["default-2"]})
    try:
        code = main(["sim", "ensemble", str(proto), "-n", "4", "--workers", "2",
                     "--seed0", "10", "--out", str(out)])
    finally:
        del os.environ[HOOKS_ENV]
    return {"code": code, "out": out, "proto": proto, "marker": marker, "tmp": tmp}


def test_every_campaign_has_a_result_and_a_failure_does_not_stop_the_others(ensemble):
    out = ensemble["out"]
    assert ensemble["code"] == 1  # one campaign failed: recorded, the rest ran
    files = sorted(p.name for p in (out / "results").glob("*.json"))
    assert files == [f"default-{i}.json" for i in range(4)]
    results = {i: json.loads((out / "results" / f"default-{i}.json").read_text())
               for i in range(4)}
    assert results[2]["status"] == "failed"
    assert "fails on purpose" in results[2]["message"]
    for i in (0, 1, 3):
        r = results[i]
        assert r["status"] == "done", r.get("message")
        assert r["sim_seed"] == 10 + i and r["order_seed"] == 1_000_010 + i
        assert r["rig_time_s"] > 60 and r["wall_s"] > 0
        params = {f["parameter"] for f in r["fits"]}
        assert {"V*", "beta", "mu_eff(V0)"} <= params
    # seeds matter: the campaigns differ
    vstar = [next(f["value"] for f in results[i]["fits"] if f["parameter"] == "V*")
             for i in (0, 1, 3)]
    assert len(set(vstar)) == 3
    lines = (out / "commands.txt").read_text().splitlines()
    assert len(lines) == 4 and "--sim-seed 13 --seed 1000013" in lines[3]
    stats = json.loads((out / "ensemble.json").read_text())
    assert stats["ran"] == 4 and stats["failed"] == ["default-2"] and stats["workers"] == 2
    assert stats["campaigns_per_core_hour"] > 0
    assert (out / "ensemble.png").stat().st_size > 10_000
    assert not list((out / "results").glob("*.tmp"))  # atomic: no leftovers


def test_a_worker_lost_mid_campaign_is_retried(ensemble):
    marker = ensemble["marker"]
    assert marker.exists(), "the hook never ended a worker"
    crashed_pid = int(marker.read_text().split("pid")[1])
    r = json.loads((ensemble["out"] / "results" / "default-1.json").read_text())
    assert r["status"] == "done"
    assert int(r["worker"].rsplit(":", 1)[1]) != crashed_pid  # a new worker process ran it


def test_summary_matches_a_hand_count_over_the_result_files(ensemble):
    out = ensemble["out"]
    rows = _csv(out / "ensemble.csv")
    done = [json.loads(p.read_text()) for p in sorted((out / "results").glob("*.json"))]
    done = [r for r in done if r["status"] == "done"]
    for parameter in ("V*", "beta"):
        row = next(r for r in rows if r["parameter"] == parameter)
        fits = [next(f for f in r["fits"] if f["parameter"] == parameter) for r in done]
        v = np.array([f["value"] for f in fits])
        e = np.array([f["stderr"] for f in fits])
        t = fits[0]["truth"]
        assert int(row["n"]) == 3
        assert float(row["mean"]) == pytest.approx(v.mean(), rel=1e-5)
        assert float(row["sd"]) == pytest.approx(v.std(ddof=1), rel=1e-5)
        assert float(row["truth"]) == pytest.approx(t, rel=1e-5)
        assert float(row["bias"]) == pytest.approx(v.mean() - t, rel=1e-4, abs=1e-12)
        c = float(np.mean(np.abs(v - t) <= e))
        assert float(row["coverage"]) == pytest.approx(c)
        p = c if 0 < c < 1 else 0.6827
        assert float(row["coverage_err"]) == pytest.approx(math.sqrt(p * (1 - p) / 3),
                                                           rel=1e-4)
        assert float(row["pull_mean"]) == pytest.approx(np.mean((v - t) / e), rel=1e-4)
    vrow = next(r for r in rows if r["parameter"] == "V*")
    assert vrow["truth_kind"] == "model" and float(vrow["truth"]) == pytest.approx(8.5e-4)
    mu0 = next(r for r in rows if r["parameter"] == "mu_eff(V0)")
    assert mu0["truth_kind"] == "noise-free fit"  # the report's mu0: no closed form


def test_running_it_again_runs_nothing_new_and_retry_failed_runs_the_failed(ensemble,
                                                                           capsys):
    out, proto = ensemble["out"], ensemble["proto"]
    before = {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    capsys.readouterr()
    code = main(["sim", "ensemble", str(proto), "-n", "4", "--seed0", "10", "--out",
                 str(out)])
    assert code == 0
    assert "4 of 4 campaigns already" in capsys.readouterr().out
    after = {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    assert after == before
    assert json.loads((out / "ensemble.json").read_text())["ran"] == 0
    code = main(["sim", "ensemble", str(proto), "-n", "4", "--seed0", "10", "--out",
                 str(out), "--retry-failed", "--workers", "1"])
    assert code == 0
    again = json.loads((out / "results" / "default-2.json").read_text())
    assert again["status"] == "done"  # the hook is gone: it runs
    after2 = {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    assert [k for k in after2 if after2[k] != before[k]] == ["default-2.json"]


def test_refit_fits_the_stored_points_again_without_running(ensemble, tmp_path, capsys,
                                                            monkeypatch):
    """--refit (after a change of the fit rules) runs no campaign: each result's fits are
    made again from its stored points, by the report's current fits."""
    import shutil

    from rig.report import fitting

    out = tmp_path / "out"
    shutil.copytree(ensemble["out"], out)
    path = out / "results" / "default-0.json"
    result = json.loads(path.read_text())
    stored = {(r["fit"], r["parameter"]): dict(r) for r in result["fits"]}
    for r in result["fits"]:  # a stale fit: what the points do not say
        r["value"], r["stderr"] = 123.0, 0.0
    path.write_text(json.dumps(result))
    real = fitting.error_scale
    monkeypatch.setattr(fitting, "error_scale",  # a changed rule: every error twice
                        lambda *a: real(*a)._replace(factor=2 * real(*a).factor))
    capsys.readouterr()
    code = main(["sim", "ensemble", str(ensemble["proto"]), "-n", "4", "--seed0", "10",
                 "--out", str(out), "--refit"])
    assert code == 0
    said = capsys.readouterr().out
    done = sum(json.loads(f.read_text())["status"] == "done"
               for f in (out / "results").glob("*.json"))  # a failed one has no points
    assert f"refitted {done} of 4 campaigns from their stored points" in said
    assert json.loads((out / "ensemble.json").read_text())["ran"] == 0
    again = json.loads(path.read_text())
    assert again["refitted"] is True and again["points"] == result["points"]
    redone = {(r["fit"], r["parameter"]): r for r in again["fits"]}
    assert redone.keys() == stored.keys()
    vstar = ("linear mu = V / V*", "V*")
    assert redone[vstar]["value"] == pytest.approx(stored[vstar]["value"], rel=1e-12)
    assert redone[vstar]["stderr"] == pytest.approx(2 * stored[vstar]["stderr"], rel=1e-12)
    assert redone[vstar]["truth"] == stored[vstar]["truth"]
    rows = {(r["variant"], r["parameter"]): r for r in _csv(out / "ensemble.csv")}
    old = {(r["variant"], r["parameter"]): r for r in _csv(ensemble["out"] / "ensemble.csv")}
    ratio = float(rows[("default", "V*")]["sd_over_stderr"]) / float(
        old[("default", "V*")]["sd_over_stderr"])
    assert ratio == pytest.approx(0.5, rel=1e-4)  # the summary is of the refitted errors


def test_other_campaigns_under_the_same_keys_are_refused_not_reused(ensemble, tmp_path,
                                                                     capsys):
    """A result's key names the variant and the index only: another --seed0 into the same
    OUT would have reported the stored campaigns as the new seeds' ones."""
    import shutil

    out = tmp_path / "out"
    shutil.copytree(ensemble["out"], out)
    before = {p.name: p.read_bytes() for p in (out / "results").glob("*.json")}
    capsys.readouterr()
    code = main(["sim", "ensemble", str(ensemble["proto"]), "-n", "4", "--seed0", "11",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert "default-0.json: campaign default-0 there ran with sim seed 10, this ensemble " \
           "asks 11" in err and "another --out" in err
    assert {p.name: p.read_bytes() for p in (out / "results").glob("*.json")} == before
    edited = tmp_path / ensemble["proto"].name  # the same file name, another protocol
    edited.write_text(ensemble["proto"].read_text().replace("repeats: 2", "repeats: 3"))
    code = main(["sim", "ensemble", str(edited), "-n", "4", "--seed0", "10", "--out",
                 str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "ran with protocol the text sha256" in err, err
    assert {p.name: p.read_bytes() for p in (out / "results").glob("*.json")} == before


def test_a_scheduler_given_by_address_and_a_varied_physics(tmp_path, capsys):
    """--scheduler: a LocalCluster the test started; --vary sets V*; the campaign's
    command re-runs it by hand to the same fitted V*."""
    from distributed import LocalCluster

    from rig.report.fitting import fits
    from rig.report.runs import load_campaign
    from rig.report.tables import points

    proto = _protocol(tmp_path)
    out = tmp_path / "out"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster:
        code = main(["sim", "ensemble", str(proto), "-n", "1", "--scheduler",
                     cluster.scheduler_address, "--vary",
                     "packing.params.linear_velocity=1e-3", "--out", str(out)])
    assert code == 0
    name = "default_linear_velocity-0.001"
    r = json.loads((out / "results" / f"{name}-0.json").read_text())
    assert r["status"] == "done" and r["physics"]["linear_velocity"] == 1e-3
    vstar = next(f for f in r["fits"] if f["parameter"] == "V*")
    assert vstar["truth"] == pytest.approx(1e-3)
    variant = out / "variants" / f"{name}.yaml"
    assert "linear_velocity: 0.001" in variant.read_text()
    # the command written for it, by hand
    cmd = shlex.split(r["command"])
    assert cmd[:2] == ["rig", "run"] and "--sim-config" in cmd
    runs = tmp_path / "by-hand"
    cmd[cmd.index("--out") + 1] = str(runs)
    assert main(cmd[1:]) == 0
    rows = fits(points(load_campaign(sorted(runs.glob("*.h5")))))
    again = next(f for f in rows if f.parameter == "V*")
    assert again.value == pytest.approx(vstar["value"], rel=1e-12)
    assert again.stderr == pytest.approx(vstar["stderr"], rel=1e-12)


def test_bad_input_is_refused_before_anything_runs(tmp_path, capsys, monkeypatch):
    proto = _protocol(tmp_path)
    out = tmp_path / "out"
    for args, needle in (
            (["--vary", "linear_velocity=1"], "dotted key"),
            (["--vary", "packing.params.no_such=1,2"], "no_such"),
            (["--vary", "packing.params.linear_velocity=-1"], "linear_velocity"),
            (["--sim-config", str(tmp_path / "missing.yaml")], "missing.yaml")):
        assert main(["sim", "ensemble", str(proto), "-n", "2", "--out", str(out),
                     *args]) == 2
        assert needle in capsys.readouterr().err
    assert main(["sim", "ensemble", str(proto), "-n", "0", "--out", str(out)]) == 2
    assert not (out / "results").exists()
    import rig.ensemble.cluster as cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    assert main(["sim", "ensemble", str(proto), "-n", "1", "--out", str(out),
                 "--scheduler", "tcp://127.0.0.1:9"]) == 3
    assert "no dask scheduler answers" in capsys.readouterr().err


def test_help_says_purpose_defaults_example_and_exit_codes(capsys):
    with pytest.raises(SystemExit) as done:
        main(["sim", "ensemble", "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    for needle in ("Run N seeded simulated campaigns", "(default: ensemble)",
                   "examples:", "rig sim ensemble demo -n 8", "exit codes:",
                   "Exit 1: some campaign failed"):
        assert needle in text
