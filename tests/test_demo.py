"""The first README command: `rig run demo --sim` then `rig report` shows the physics.

Every pull of the demo reaches a steady state under the report's own rule, and its
figure 3 data (points.csv) has the vibrated packing below the unvibrated one at every
velocity, with a friction that grows almost linearly with V once vibrated and barely
without: the paper's figure 3 in miniature.
"""

from __future__ import annotations

import csv
from pathlib import Path

import h5py
import pytest

from rig.cli import main


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("demo")
    assert main(["run", "demo", "--sim", "--out", str(tmp / "runs")]) == 0
    (run,) = (tmp / "runs").glob("demo-*.h5")
    assert main(["report", str(run), "--out", str(tmp / "report")]) == 0
    return run, tmp / "report"


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_every_demo_pull_is_steady(demo: tuple[Path, Path]):
    run, report = demo
    with h5py.File(run, "r") as f:
        pulls = [u for u in f["/entry/units"] if "-s1-" in u]
    units = _rows(report / "units.csv")
    assert [r for r in units if r["note"].startswith("GAP")] == []
    got = [r for r in units if r["intruder"] == "wire"]
    assert sorted(r["unit_id"] for r in got) == sorted(pulls) and len(got) == 12
    for r in got:
        assert r["steady"] == "True", (r["unit_id"], r["window_rule"])
        assert r["note"] == "", (r["unit_id"], r["note"])
    fits = _rows(report / "fits.csv")
    assert not [r for r in fits if r["fit"].startswith("left out")]
    assert all(r["steady"] == "True" for r in _rows(report / "points.csv"))


def test_demo_figure3_shows_vibration_lowering_friction(demo: tuple[Path, Path]):
    _, report = demo
    assert (report / "figure3-wire.png").stat().st_size > 10_000
    mu: dict[str, dict[float, float]] = {}
    for p in _rows(report / "points.csv"):
        assert p["series"] == "wire" and int(p["count"]) == 2
        mu.setdefault(p["vibration"], {})[round(float(p["velocity_mm_s"]), 2)] = float(
            p["mu_eff"])
    assert sorted(mu) == ["0 %", "100 %"]
    assert sorted(mu["0 %"]) == sorted(mu["100 %"]) == [0.03, 0.1, 0.33]  # mm/s
    for v in mu["0 %"]:
        assert mu["100 %"][v] < 0.5 * mu["0 %"][v], v  # vibration lowers the friction
    quiet, shaken = (sorted(mu[k].items()) for k in ("0 %", "100 %"))
    # vibrated: grows with V, about as V / V* (x 10 in V gives x 8 .. 14 in mu) ...
    assert [m for _, m in shaken] == sorted(m for _, m in shaken)
    assert 8 < shaken[-1][1] / shaken[0][1] < 14
    # ... unvibrated: barely (the paper's weak logarithmic hardening, within the scatter)
    assert 0.85 < quiet[-1][1] / quiet[0][1] < 1.25
    (vstar,) = [r for r in _rows(report / "fits.csv") if r["parameter"] == "V*"]
    assert vstar["vibration"] == "100 %" and vstar["unit"] == "mm/s"
    assert 0.6 < float(vstar["value"]) < 1.1


def test_the_demo_s_csv_files_speak_the_figures_units(demo: tuple[Path, Path]):
    """Every CSV header names its unit, in the units of the figures and the CLI:
    velocities in mm/s, lengths in mm, accelerations in g (never a bare SI suffix)."""
    _, report = demo
    for name in ("units.csv", "points.csv", "fits.csv"):
        header = (report / name).read_text().splitlines()[0].split(",")
        assert not [h for h in header if h.endswith(("_m", "_m_s", "_m_s2"))], (name, header)
    units = _rows(report / "units.csv")
    assert {round(float(r["velocity_mm_s"]), 2) for r in units} == {0.03, 0.1, 0.33}
    assert all(abs(float(r["travel_mm"]) - 10.0) < 0.1 for r in units)  # 10 mm pulls
    shaken = [r for r in units if r["vibration"] == "100 %"]
    assert all(0.2 < float(r["accel_rms_g"]) < 0.5 for r in shaken)  # 0.35 g at full drive
    assert all(float(r["lid_height_mm"]) > 10 for r in units)
    for r in _rows(report / "fits.csv"):
        assert "m/s" not in r["note"].replace("mm/s", ""), r["note"]


def test_the_readme_s_claims_about_the_run_file_hold_on_the_demo_s(demo):
    """README, "The run file": NX_class on every group, units on every numeric dataset,
    appendable datasets chunked and deflate-compressed (gzip level 1, docs/run-file.md)."""
    run, _ = demo
    problems: list[str] = []

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Group) and "NX_class" not in obj.attrs:
            problems.append(f"group {name}: no NX_class")
        if isinstance(obj, h5py.Dataset):
            if obj.dtype.kind in "fiu" and obj.dtype.names is None and "units" not in obj.attrs:
                problems.append(f"dataset {name}: no units")
            if obj.maxshape and obj.maxshape[0] is None:
                if obj.chunks is None or (obj.compression, obj.compression_opts) != ("gzip", 1):
                    problems.append(f"dataset {name}: {obj.chunks} {obj.compression}")

    with h5py.File(run, "r") as f:
        f.visititems(visit)
        appendable = []
        f.visititems(lambda n, o: appendable.append(n) if isinstance(o, h5py.Dataset)
                     and o.maxshape and o.maxshape[0] is None else None)
    assert not problems, problems[:10]
    assert len(appendable) > 20  # the claim was tested on the channels, not on nothing


def test_the_readme_s_demo_figures_are_this_run_s(demo):
    """README, "The two commands": the numbers it quotes for the demo (seeded: the
    protocol's order seed, --sim-seed 0) are what this run and report give, to the
    digits shown; and docs/report.md's phi on the simulated rig."""
    _, report = demo
    root = Path(__file__).resolve().parents[1]
    readme = " ".join((root / "README.md").read_text(encoding="utf-8").split())
    mu = {(p["vibration"], round(float(p["velocity_mm_s"]), 2)): float(p["mu_eff"])
          for p in _rows(report / "points.csv")}
    for v, name in ((0.03, "0.033 mm/s"), (0.33, "0.33 mm/s")):
        shown = f"{mu['100 %', v]:.2f} against {mu['0 %', v]:.2f} at {name}"
        assert shown in readme, f"README: the demo now gives {shown}"
    (vstar,) = [r for r in _rows(report / "fits.csv") if r["parameter"] == "V*"]
    shown = f"V\\* = {float(vstar['value']):.3f} ± {float(vstar['stderr']):.3f} mm/s"
    assert shown in readme, f"README: the demo now fits {shown}"
    units = [r for r in _rows(report / "units.csv") if r["intruder"] == "wire"]
    starts = [float(r["window_start_mm"]) for r in units]
    shown = f"the window starts {min(starts):.1f} to {max(starts):.1f} mm in"
    assert shown in readme, f"README: the demo's windows now start {shown}"
    doc = " ".join((root / "docs" / "report.md").read_text(encoding="utf-8").split())
    phis = {f"{float(r['phi']):.4f}" for r in units}
    assert len(phis) == 1 and f"phi comes out {phis.pop()}" in doc, phis
