"""rig.report on hand-made run files: known forces, gaps, unreadable input, the page.

The run files are written with rig.storage's own writer, so the layout is the engine's;
the force records have a known steady mean and a known start-up overshoot.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.signal import lfilter

from rig.analysis import wire_mu
from rig.cli import report as cmd
from rig.report.runs import ReportError, cell_from_rig_text, load_campaign
from rig.report.tables import points
from rig.storage.runfile import RunFile, RunMeta
from rig.storage.schema import PULL_FORCE
from rig.storage.schema import Summary as S

RIG_TEXT = """rig: hand-made
cell:
  wire_surface: 6e-5 m**2
  wire_depth: 13 mm
  grain_diameter: 1.2 mm
  grain_density: 2600 kg/m**3
"""

RATE = 20.0  # 12 mm at 10 um/s: 24 000 samples


def _force(rng: np.random.Generator, mean: float, n: int, v: float) -> np.ndarray:
    """A wire pull's force: rise, overshoot relaxing over 1 mm of travel, AR(1) noise."""
    x = v * np.arange(n) / RATE
    shape = (1 - np.exp(-x / 5e-5)) * (1 + 0.3 * np.exp(-x / 1e-3))
    noise = lfilter([1.0], [1.0, -0.9], rng.normal(0, 0.02 * abs(mean), n))  # AR(1), rho 0.9
    return mean * shape + noise


def make_run(path: Path, *, means: dict[str, float], failed: tuple[str, ...] = (),
             missing: tuple[str, ...] = (), interrupted: str | None = None,
             seed: int = 0, close: bool = True,
             velocities: dict[str, float] | None = None) -> Path:
    """A run of pulls at 100 %, at 10 um/s unless ``velocities`` says otherwise: unit id
    -> steady mean force (N)."""
    rng = np.random.default_rng(seed)
    ids = [*means, *failed, *missing] + ([interrupted] if interrupted else [])
    units = [{"id": u, "index": i, "label": f"pull {u}",
              "params": {"velocity_m_s": 1e-5, "vibration": "100 %", "repeat": i + 1}}
             for i, u in enumerate(ids)]
    meta = RunMeta(run_id=path.stem, protocol_name="hand", protocol_text="protocol: hand\n",
                   rig_config_text=RIG_TEXT, units=units, order="sequential")
    run = RunFile.create(path, meta)
    for i, (uid, mean) in enumerate(means.items()):
        v = (velocities or {}).get(uid, 1e-5)
        n = int(0.012 / v * RATE)  # 12 mm of travel
        params = {"velocity_m_s": v, "vibration": "100 %", "vibration_value": 1.0,
                  "vibration_kind": "fraction", "repeat": i + 1}
        u = run.unit(uid, params, label=f"pull {uid}", index=i)
        ch = u.channel(PULL_FORCE, "N", rate_hz=RATE, t0_s=100.0 + i)
        ch.append(_force(rng, mean, n, v))
        u.end("done", {S.COMMANDED_VELOCITY: v, S.TRAVEL: 0.012, S.INTRUDER: "wire",
                       S.BEAD_DIAMETER: 0.0, S.DRIVE_FRACTION: 1.0})
    v = 1e-5
    for uid in failed:
        u = run.unit(uid, {"velocity_m_s": v, "vibration": "100 %"}, label=f"pull {uid}")
        u.channel(PULL_FORCE, "N", rate_hz=RATE, t0_s=0.0).append(np.zeros(10))
        u.end("failed: overload", {S.INTRUDER: "wire"})
    if interrupted:
        u = run.unit(interrupted, {"velocity_m_s": v, "vibration": "100 %"})
        u.channel(PULL_FORCE, "N", rate_hz=RATE, t0_s=0.0).append(np.zeros(10))
        run.flush()
    if close:
        run.close("done" if not interrupted else "interrupted", "test", {"done": len(means)})
    return path


def test_known_force_recovered_and_gaps_named(tmp_path: Path) -> None:
    truth = {"u0000-a": 2.0e-4, "u0001-b": 2.2e-4, "u0002-c": 1.9e-4}
    path = make_run(tmp_path / "r.h5", means=truth, failed=("u0003-f",),
                    missing=("u0004-m",), seed=1)
    c = load_campaign([path])
    got = {r.unit_id: r for r in c.pulls}
    assert set(got) == set(truth)
    for uid, mean in truth.items():
        r = got[uid]
        assert r.steady
        # the window starts after the overshoot (1 mm e-folding): at least 3 mm in
        assert r.window_start_m >= 3e-3
        assert abs(r.force_n - mean) < 4 * r.force_stderr, (uid, r.force_n, r.force_stderr)
        assert r.force_stderr > 0
        assert math.isclose(r.mu_eff, wire_mu(r.force_n, c.cell).value, rel_tol=1e-12)
    gaps = {g.unit_id: g.what for g in c.gaps}
    assert gaps == {"u0003-f": "failed: overload", "u0004-m": "not run"}
    (pt,) = points(c)
    assert pt.count == 3
    assert math.isclose(pt.force_n, np.mean([got[u].force_n for u in truth]), rel_tol=1e-12)
    assert math.isclose(pt.force_rms, np.std([got[u].force_n for u in truth], ddof=1),
                        rel_tol=1e-9)


def test_cell_from_the_stored_rig_config() -> None:
    cell, geo, notes = cell_from_rig_text(RIG_TEXT.replace("13 mm", "20 mm"))
    assert cell.h == pytest.approx(0.020)
    assert cell.S_t == pytest.approx(6e-5)
    assert geo is None and not notes
    text = RIG_TEXT + "  grain_mass: 0.5 kg\n  cell_length: 19 cm\n  cell_width: 23 mm\n"
    _, geo, _ = cell_from_rig_text(text)
    assert geo is not None and geo.cell_length_m == pytest.approx(0.19)
    _, _, notes = cell_from_rig_text("rig: x\n")
    assert any("no cell section" in n for n in notes)


def test_unfinished_run_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = make_run(tmp_path / "open.h5", means={"u0000-a": 2e-4}, interrupted="u0001-i",
                    close=False)
    out = tmp_path / "rep"
    rc = cmd.main([str(path), "--out", str(out)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "u0001-i" in err and "running" in err
    rows = list(csv.DictReader((out / "units.csv").open()))
    assert [r["unit_id"] for r in rows] == ["u0000-a", "u0001-i"]
    assert rows[1]["note"].startswith("GAP: running")
    page = (out / "report.html").read_text()
    assert "u0001-i" in page and "Gaps" in page


def test_unreadable_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cmd.main([str(tmp_path / "nope.h5")]) == 2
    assert "no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    assert cmd.main([str(junk), "--out", str(tmp_path / "o")]) == 2
    assert "cannot be read as a run file" in capsys.readouterr().err
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=[1, 2])
    assert cmd.main([str(other), "--out", str(tmp_path / "o")]) == 2
    assert "not a sonorig run file" in capsys.readouterr().err
    empty = tmp_path / "emptydir"
    empty.mkdir()
    assert cmd.main([str(empty)]) == 2
    with pytest.raises(ReportError):
        load_campaign([])


def test_page_is_self_contained(tmp_path: Path) -> None:
    means = {f"u{i:04d}-r": 2e-4 * (1 + 0.03 * i) for i in range(3)}
    path = make_run(tmp_path / "r.h5", means=means, seed=3)
    out = tmp_path / "rep"
    assert cmd.main([str(path), "--out", str(out)]) == 0
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page
    assert "src=\"http" not in page and "href=\"http" not in page
    for name in ("units.csv", "points.csv", "fits.csv", "figure3-wire.png"):
        assert (out / name).stat().st_size > 0
    assert len(list(csv.DictReader((out / "points.csv").open()))) == 1


KILLED = """protocol: killed
rig: {rig}
seed: 3
steps:
  - sweep:
      over: {{vibration: [100 %], velocity: [1 mm/s, 2 mm/s]}}
      repeats: 6
      each:
        - prepare: {{vibration: 100 %, duration: 30 s, record: {{lid: {{stats: 10 s}}}}}}
        - tare: {{}}
        - pull: {{intruder: wire, distance: 6 mm, return: true}}
on_fault: {{default: abort}}
"""


def test_report_on_a_run_killed_mid_way(tmp_path: Path) -> None:
    """kill -9 of a real `rig run`: the report reads the crashed file and names the gaps."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    rig = Path(__file__).resolve().parent.parent / "protocols" / "rigs" / "sim.yaml"
    prot = tmp_path / "killed.yaml"
    prot.write_text(KILLED.format(rig=rig), encoding="utf-8")
    runs = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "rig.cli", "run", str(prot), "--sim",
                             "--out", str(runs)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        done = 0
        while time.monotonic() < deadline and proc.poll() is None:
            journals = list(runs.glob("*.journal.jsonl")) if runs.exists() else []
            if journals:
                lines = journals[0].read_text().splitlines()
                done = sum(1 for ln in lines if ln.strip().endswith("}")
                           and json.loads(ln).get("event") == "unit_done")
                if done >= 2:
                    break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    (h5,) = runs.glob("*.h5")
    out = tmp_path / "rep"
    assert cmd.main([str(h5), "--out", str(out)]) == 0
    c = load_campaign([h5])
    assert c.runs[0].status.startswith("interrupted")  # killed: no writer left, not "running"
    assert len(c.pulls) >= 2
    assert len(c.pulls) + len(c.gaps) == 12
    assert any(g.what == "not run" for g in c.gaps)
    rows = list(csv.DictReader((out / "units.csv").open()))
    assert len(rows) == 12


def test_a_pushing_drag_is_flagged_and_no_vstar_is_made_up(tmp_path: Path) -> None:
    """A negative mean force (a tare caught while the force still crept) is named, and the
    linear fit says why it has no V* instead of failing or inventing one."""
    path = make_run(tmp_path / "r.h5", means={"u0000-a": -2e-4, "u0001-b": -2.1e-4}, seed=5,
                    velocities={"u0001-b": 2e-5})
    c = load_campaign([path])
    assert all("negative mean force" in r.note for r in c.pulls)
    out = tmp_path / "rep"
    assert cmd.main([str(path), "--out", str(out)]) == 0
    (row,) = [r for r in csv.DictReader((out / "fits.csv").open()) if r["parameter"] == "V*"]
    assert row["value"] == "" and row["stderr"] == "" and "not fitted" in row["note"]


def test_a_frequency_response_run_has_its_data_in_a_csv(tmp_path):
    from rig.cli import main

    assert main(["run", "frequency-response", "--sim", "--out", str(tmp_path / "runs")]) == 0
    assert cmd.main([str(tmp_path / "runs"), "--out", str(tmp_path / "rep")]) == 0
    rows = list(csv.DictReader((tmp_path / "rep" / "frequency-response.csv").open()))
    freqs = sorted({float(r["frequency_hz"]) for r in rows})
    assert freqs[0] == 50.0 and freqs[-1] == 1000.0 and len(freqs) >= 10
    assert all(0.0 < float(r["accel_rms_g"]) < 10.0 for r in rows)  # in g, not m/s^2


def test_the_page_says_each_definition_once_not_in_every_fit_row(tmp_path: Path) -> None:
    from rig.report.page import fits_table
    from rig.report.tables import FitRow

    rows = [FitRow("F_b = a + b D", "bead", "0 %", 3.3e-5, "slope b", 12.0, 1.0, "N/m", 4,
                   0.8, 0.5, "4 diameters",
                   "dF_b / dD of F_b = a + b D") for _ in range(3)]
    html = fits_table(rows)
    assert html.count("dF_b / dD of F_b = a + b D") == 1
    assert "<dt>slope b</dt>" in html and "<th>definition</th>" not in html
