"""Duration and data-volume estimates, against hand computations."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.protocol import auto_rate, load_protocol, loads_protocol

ROOT = Path(__file__).resolve().parents[1]
LAB = load_rig_config(filled_lab_path())  # 5 mm/s, 50 mm, 1 kS/s force


def _plan(steps: str):
    return loads_protocol(f"protocol: e\nsteps:\n{steps}", "e.yaml", rig=LAB)


def test_auto_rate_is_one_sample_per_micrometre_within_hardware_limits():
    assert auto_rate(1e-6, 1000.0) == 1.0
    assert auto_rate(3.3e-5, 1000.0) == pytest.approx(33.0)
    assert auto_rate(1e-7, 1000.0) == 1.0  # at least 1 S/s
    assert auto_rate(5e-3, 1000.0) == 1000.0  # at most the hardware rate
    assert auto_rate(5e-4, 100.0) == 100.0
    assert auto_rate(None, 1000.0) == 1.0  # a step that does not move


def test_auto_outside_a_pull_stores_one_sample_a_second():
    plan = _plan("  - wait: {duration: 100 s, record: {force: auto, lid: off}}\n")
    assert plan.units[0].estimated_bytes == 100 * 1 * 8


@settings(derandomize=True, max_examples=60)
@given(st.floats(1e-7, 1e-2), st.floats(1e-7, 1e-2), st.floats(1.0, 1e5))
def test_auto_rate_is_monotone_and_bounded(v1, v2, hw):
    lo, hi = sorted((v1, v2))
    assert 1.0 <= auto_rate(lo, hw) <= auto_rate(hi, hw) <= hw


def test_a_slow_pull_by_hand():
    # 20 mm at 10 um/s: 2000 s, the return at 5 mm/s: 4 s, settle 6 s.
    # force auto: 10 S/s x 2006 s recorded (settle + pull) x 8 B; lid off;
    # accel {stats: 1 s}: 2006 rows of 4 values x 8 B; the return, recorded by the engine
    # whatever the step says: force 1 kS/s and lid 100 S/s raw for 4 s.
    plan = _plan("  - pull: {vibration: 0 %, velocity: 10 um/s, distance: 20 mm, return: true,"
                 " settle: 6 s, record: {force: auto, lid: off, accel: {stats: 1 s}}}\n")
    (unit,) = plan.units
    assert unit.estimated_s == pytest.approx(6 + 2000 + 4)
    assert unit.estimated_bytes == 10 * 2006 * 8 + 2006 * 4 * 8 + (1000 + 100) * 4 * 8


def test_a_pull_by_duration_and_snapshots_by_hand():
    # 10 min at 33 um/s (19.8 mm); force raw at its 1 kHz; accel 1 s every 1 min:
    # 10 snapshots of 25600 samples; lid 100 Hz -> decimate 10 Hz.
    plan = _plan("  - pull: {vibration: 100 %, velocity: 33 um/s, duration: 10 min, record: "
                 "{force: raw, lid: {decimate: 10 Hz}, accel: 1 s every 1 min}}\n")
    (unit,) = plan.units
    assert unit.estimated_s == pytest.approx(600)
    assert unit.estimated_bytes == 1000 * 600 * 8 + 10 * 600 * 8 + 10 * 25600 * 8


def test_defaults_prepare_tare_wait_home_operator_by_hand():
    # prepare 1 h: lid stats 1 s (3600 rows x 32 B), accel 1 s every 10 min (6 x 25600 x 8);
    # tare: 60 s waiting for the force to settle (two 30 s windows) + 1 s, force and lid
    # raw (1 kS/s, 100 S/s);
    # wait 10 min with lid stats 1 s; home: 50 mm at 5 mm/s = 10 s, force and lid raw.
    plan = loads_protocol(
        "protocol: e\nattended: true\nsteps:\n"
        "  - prepare: {vibration: 100 %, duration: 1 h}\n  - tare\n"
        "  - wait: {duration: 10 min}\n  - home\n  - operator: reset the depth\n",
        "e.yaml", rig=LAB)
    secs = [u.estimated_s for u in plan.units]
    assert secs == pytest.approx([3600, 61, 600, 10, 0])
    sizes = [u.estimated_bytes for u in plan.units]
    raw = (1000 + 100) * 8  # bytes per second of force and lid raw
    assert sizes == [3600 * 32 + 6 * 25600 * 8, 61 * raw, 600 * 32, 10 * raw, 0]
    assert plan.estimated_s == pytest.approx(sum(secs))
    assert plan.estimated_bytes == sum(sizes)


def test_frequency_response_by_hand():
    # 50..1000 Hz by 10 Hz: 96 frequencies x 2 s dwell; accel stats 1 s (default) 192 rows.
    plan = _plan("  - frequency_response: {frequencies: {from: 50 Hz, to: 1000 Hz, "
                 "step: 10 Hz}}\n")
    (unit,) = plan.units
    assert unit.estimated_s == pytest.approx(96 * 2)
    assert unit.estimated_bytes == 192 * 32


def test_paper_wire_total_by_hand():
    plan = load_protocol(ROOT / "protocols" / "paper-wire.yaml", rig=LAB, seed=3)
    velocities = [1e-6, 3.3e-6, 1e-5, 3.3e-5, 1e-4, 3.3e-4, 1e-3, 5e-3]
    per_pass = sum(4 * 3600 + 61 + 10 + 0.02 / v + 0.02 / 5e-3 for v in velocities)
    assert plan.estimated_s == pytest.approx(2 * 5 * per_pass)
    assert 390 < plan.estimated_s / 3600 < 410


def test_demo_total_by_hand():
    plan = load_protocol(ROOT / "protocols" / "demo.yaml", rig=LAB)
    # prepare 120 s, tare 60 s settling + 1 s, 12 pulls of 10 mm (3 velocities x 2
    # levels x 2 repeats) with 2 s settle and the return at 5 mm/s
    pulls = sum(2 + 10e-3 / v + 10e-3 / 5e-3 for v in (3.3e-5, 1e-4, 3.3e-4)) * 2 * 2
    assert plan.estimated_s == pytest.approx(181 + pulls)
