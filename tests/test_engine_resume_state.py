"""A resumed run measures what an uninterrupted one does: the rig state that later units
depend on (tare, intruder, drive, calibration, stage position) carries over."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from enginekit import SIM_RIG, protocol, run

from rig.storage import Journal
from rig.storage.schema import PULL_FORCE, Attempt, Exit, Units

ONE_TARE = """
protocol: onetare
rig: {rig}
seed: 3
steps:
  - prepare: {{vibration: 100 %, duration: 20 s, record: {{lid: {{stats: 1 s}}}}}}
  - tare: {{duration: 1 s}}
  - sweep:
      over: {{vibration: [0 %, 100 %], velocity: [1 mm/s, 3.3 mm/s]}}
      order: sequential
      each:
        - pull: {{intruder: wire, distance: 2 mm, return: true, record: {{force: raw}}}}
on_fault: {{default: abort}}
"""


def pull_forces(path) -> dict[str, float]:
    """Mean force over the second half of each unit's done pull [N]."""
    out = {}
    with h5py.File(path, "r") as f:
        for uid, g in f[Units.PATH].items():
            for a in g.values():
                if a.attrs.get(Attempt.STATUS) == "done" and PULL_FORCE in a:
                    x = a[PULL_FORCE][:]
                    out[uid] = float(np.mean(x[len(x) // 2:]))
    return out


def test_a_resumed_run_keeps_the_tare_and_measures_the_same_forces(tmp_path):
    path = protocol(tmp_path, ONE_TARE.format(rig=SIM_RIG))
    whole = run(path, out=tmp_path / "whole")
    assert whole.outcome.status == "done", whole.outcome.reason
    reference = pull_forces(whole.paths.run_file)
    assert len(reference) == 4

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0004"):
            engine.request_abort("SIGTERM received")

    first = run(path, on_event=stop, out=tmp_path / "cut")
    assert first.outcome.status == "interrupted"
    second = run(path, resume_paths=first.paths)
    assert second.outcome.status == "done", second.outcome.reason
    resumed = pull_forces(first.paths.run_file)
    assert set(resumed) == set(reference)
    for uid, f in reference.items():
        # Different noise draws (a new simulated rig) but the same physics: within the
        # simulator's 5 % run-to-run scatter, never the probe's 1 N preload.
        assert resumed[uid] == pytest.approx(f, rel=0.2, abs=2e-3), uid
    restored = [m for k, m, _ in second.events if k == "restored"]
    assert restored and "tare" in restored[0]
    # The counts are over both sessions of the run.
    assert second.outcome.counts["done"] == 6
    with h5py.File(first.paths.run_file, "r") as f:
        assert f[Exit.PATH].attrs[Exit.count("done")] == 6


def test_the_journal_holds_the_rig_state_each_unit_starts_from(tmp_path):
    res = run(protocol(tmp_path, ONE_TARE.format(rig=SIM_RIG)))
    starts = [r for r in Journal(res.paths.journal).records()
              if r.get("event") == "unit_started"]
    tare_after = {r["unit"]: r["state"]["tare_n"] for r in starts}
    assert tare_after["u0000-prepare"] == 0.0
    assert tare_after["u0002-s1-vib0pct-v1000ums-r1"] == pytest.approx(1.0, abs=0.01)
    assert starts[-1]["state"]["intruder"] == {"name": "wire", "bead_diameter_m": None}


def test_a_tare_refuses_to_zero_a_force_beyond_the_tension_limit(tmp_path):
    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "tare" in message:
            sim.overload_force(3.5)  # on the probe, above (M2 - M1) g = 2.94 N, in range

    text = ONE_TARE.format(rig=SIM_RIG).replace("default: abort", "overload: abort")
    res = run(protocol(tmp_path, text), on_event=inject)
    assert res.outcome.status == "faulted"
    assert "overload" in res.outcome.reason
    tares = [d for k, _, d in res.events if k == "tare"]
    assert tares == []  # nothing was zeroed


def test_a_run_begun_before_units_were_required_resumes_reading_its_numbers_in_si(
        tmp_path, capsys):
    """A protocol written with bare SI numbers (valid before units were required) that a
    run started with: `rig resume RUN.h5` reads them in SI again, says so, and the resumed
    pulls measure what an uninterrupted run of the same protocol with units does."""
    from rig.cli import main
    from rig.units import bare_numbers_in_si

    with_units = run(protocol(_mkdir(tmp_path / "u"), ONE_TARE.format(rig=SIM_RIG)),
                     out=tmp_path / "whole")
    reference = pull_forces(with_units.paths.run_file)
    bare = (ONE_TARE.format(rig=SIM_RIG).replace("duration: 20 s", "duration: 20")
            .replace("duration: 1 s", "duration: 1")
            .replace("[1 mm/s, 3.3 mm/s]", "[0.001, 0.0033]")
            .replace("distance: 2 mm", "distance: 0.002"))
    path = protocol(tmp_path, bare)
    assert main(["validate", str(path)]) == 2  # a new run of it is refused

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0004"):
            engine.request_abort("SIGTERM received")

    with bare_numbers_in_si():  # as the software before units were required read it
        first = run(path, on_event=stop, out=tmp_path / "cut")
    assert first.outcome.status == "interrupted"
    journal = first.paths.journal  # an old journal: it says nothing of units
    lines = journal.read_text().splitlines()
    old = json.loads(lines[0])
    assert old.pop("units_required") is True
    journal.write_text("\n".join([json.dumps(old), *lines[1:]]) + "\n")
    capsys.readouterr()
    assert main(["resume", str(first.paths.run_file)]) == 0
    out = capsys.readouterr().out
    assert "before units were required" in out and "read in SI" in out
    resumed = pull_forces(first.paths.run_file)
    assert set(resumed) == set(reference)
    for uid, f in reference.items():
        assert resumed[uid] == pytest.approx(f, rel=0.2, abs=2e-3), uid


def _mkdir(p):
    p.mkdir(parents=True, exist_ok=True)
    return p
