"""Interlocks and the steps beyond prepare/tare/pull, on the simulated rig."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from enginekit import SIM_RIG, protocol, run

from rig.engine.tare import TARE_WINDOW_S
from rig.storage import Journal
from rig.storage.schema import (
    FREQUENCY_RESPONSE,
    MIN_SUFFIX,
    PREPARE_ACCEL_SNAPSHOTS,
    PULL_FORCE,
    PULL_LID,
    STATS_SUFFIX,
    Attempt,
    Channel,
    Events,
    FrequencyResponse,
    SnapshotsTable,
    StatsTable,
    Summary,
    attempt_name,
    attempt_path,
    unit_path,
)

G = 9.80665

SHAKEN = """
protocol: shaken
rig: {rig}
steps:
  - prepare: {{vibration: 100 %, duration: 5 min,
               record: {{lid: {{stats: 10 s}}, accel: 1 s every 1 min}}}}
  - tare: {{}}
  - pull: {{vibration: 100 %, velocity: 1 mm/s, distance: 2 mm, return: true,
            record: {{force: auto}}}}
interlocks:
  accel_rms: {{min: 0.25 g, max: 0.6 g}}
  lid_jump: 0.5 mm
  settle: 30 s
  hysteresis: 10 %
on_fault: {{accel_out_of_band: suspend, lid_jump: skip_unit, default: abort}}
"""


def test_a_sagging_amplifier_suspends_until_the_vibration_is_back(tmp_path):
    state = {"sagged": False}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0000") and not state["sagged"]:
            state["sagged"] = True
            sim.sag_amplifier(0.3)
        elif kind == "suspended":
            sim.sag_amplifier(1.0)

    res = run(protocol(tmp_path, SHAKEN.format(rig=SIM_RIG)), on_event=inject)
    assert res.outcome.status == "done", res.outcome.reason
    faults = [d["fault"] for k, _, d in res.events if k == "fault"]
    assert faults == ["accel_out_of_band"]
    rec = [d for k, _, d in res.events if k == "recovered"]
    assert rec and rec[0]["waited_s"] >= 30.0  # in band for the settle time first
    with h5py.File(res.paths.run_file, "r") as f:
        prep = f[unit_path("u0000-prepare")]
        assert prep[attempt_name(1)].attrs[Attempt.STATUS] == "failed: accel_out_of_band"
        assert prep[attempt_name(2)].attrs[Attempt.STATUS] == "done"
        snaps = prep[attempt_name(2)][PREPARE_ACCEL_SNAPSHOTS]
        rms = snaps[SnapshotsTable.RMS][:] / G
        assert len(rms) == 5 and np.all((rms > 0.25) & (rms < 0.6))
        kinds = [k.decode() for k in f[Events.at(Events.KIND_FIELD)][:]]
        assert kinds.count("suspended") == 1 and kinds.count("recovered") == 1


def test_a_knocked_lid_spoils_the_preparation_which_is_skipped(tmp_path):
    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0000"):
            sim.knock_lid(2e-3, at=sim.clock.now() + 150.0)  # mid-preparation

    res = run(protocol(tmp_path, SHAKEN.format(rig=SIM_RIG)), on_event=inject)
    assert res.outcome.status == "done"
    assert [d["fault"] for k, _, d in res.events if k == "fault"] == ["lid_jump"]
    journal = Journal(res.paths.journal)
    skipped = [r["unit"] for r in journal.records() if r.get("event") == "unit_skipped"]
    assert skipped == ["u0000-prepare"]
    assert {"u0001-tare", "u0002-pull"} <= journal.done()
    msg = next(m for k, m, _ in res.events if k == "fault")
    assert "jumped" in msg and "mm" in msg


STEPS = """
protocol: steps
rig: {rig}
attended: true
steps:
  - home: {{}}
  - wait: {{duration: 20 s, vibration: 50 %}}
  - frequency_response: {{frequencies: [300 Hz, 400 Hz, 500 Hz], vibration: 100 %, dwell: 2 s}}
  - operator: {{message: glue the 3 mm bead on the wire}}
  - tare: {{}}
  - pull: {{intruder: {{bead: 3 mm}}, vibration: 0 %, velocity: 2 mm/s, distance: 3 mm,
           return: true, record: {{force: raw, lid: {{decimate: 10 Hz}}}}}}
  - pull: {{intruder: {{bead: 3 mm}}, vibration: 0.2 g, velocity: 2 mm/s, distance: 3 mm,
           return: true, record: {{force: {{stats: 0.1 s}}, lid: off}}}}
"""


def test_every_other_step_and_recording_policy(tmp_path):
    mounted = []

    def watch(sim, engine, kind, message, data):
        if kind == "mount":
            mounted.append(sim.physics.intruder)

    res = run(protocol(tmp_path, STEPS.format(rig=SIM_RIG)), on_event=watch)
    assert res.outcome.status == "done", res.outcome.reason
    kinds = res.kinds()
    assert "operator" in kinds and "operator_confirmed" in kinds and "calibration" in kinds
    assert mounted and mounted[0][0] == 3e-3  # the simulated operator mounted the bead
    with h5py.File(res.paths.run_file, "r") as f:
        fr = f[attempt_path("u0002-frequency_response", 1)][FREQUENCY_RESPONSE]
        freqs, rms = fr[FrequencyResponse.FREQUENCY][:], fr[FrequencyResponse.RMS][:]
        assert list(freqs) == [300.0, 400.0, 500.0]
        assert rms[1] > rms[0] and rms[1] > rms[2]  # the packing resonates near 400 Hz
        raw = f[attempt_path("u0005-pull", 1)]
        assert raw[PULL_FORCE].attrs[Channel.KIND] == "raw"
        assert raw[PULL_FORCE].attrs[Channel.RATE_HZ] > 1000
        assert raw[PULL_LID].attrs[Channel.RATE_HZ] == 10.0 and PULL_LID + MIN_SUFFIX in raw
        assert raw.attrs[Summary.attr(Summary.INTRUDER)] == "bead"
        stats = f[attempt_path("u0006-pull", 1)]
        assert PULL_FORCE + STATS_SUFFIX in stats and PULL_LID not in stats
        t = stats[PULL_FORCE + STATS_SUFFIX][StatsTable.T][:]
        assert np.allclose(np.diff(t), 0.1, rtol=0.02)
        # A level in g was reached through the accelerometer calibration.
        assert 0 < stats.attrs[Summary.attr(Summary.DRIVE_FRACTION)] < 1


CREEP = """
protocol: creep
rig: {rig}
steps:
  - tare: {{}}
  - pull: {{vibration: 0 %, velocity: 2 mm/s, distance: 4 mm, return: true,
           record: {{force: auto}}}}
  - tare: {{}}
"""


def test_a_tare_waits_for_the_force_to_stop_creeping_after_a_pull(tmp_path):
    res = run(protocol(tmp_path, CREEP.format(rig=SIM_RIG)))
    assert res.outcome.status == "done"
    tares = [d for k, _, d in res.events if k == "tare"]
    assert len(tares) == 2
    # At rest from the start: two windows agree at once. After the pull the held force
    # creeps away (30 s in the simulator): the tare waits it out.
    assert tares[0]["settle_s"] == pytest.approx(2 * TARE_WINDOW_S, abs=0.1)
    assert tares[1]["settle_s"] >= 4 * TARE_WINDOW_S
    # The second tare is the first one's zero to 20 uN, below the drag of a slow pull
    # (the driver accumulates: the second adds what is left of the held force, which
    # was 70 mN when tared at once).
    assert abs(tares[1]["tare_n"] - tares[0]["tare_n"]) < 2e-5
