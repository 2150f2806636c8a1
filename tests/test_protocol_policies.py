"""Fault policies, interlocks, resume, record defaults and the shorthand forms."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from labrig import filled_lab_path

from rig.config import load_rig_config
from rig.protocol import FAULT_KINDS, Record, Wait, loads_protocol

ROOT = Path(__file__).resolve().parents[1]
LAB = load_rig_config(filled_lab_path())


def _plan(text: str):
    return loads_protocol("protocol: p\n" + text, "p.yaml", rig=LAB)


def test_fault_policy_by_kind_then_default():
    plan = _plan("steps: [home]\non_fault: {link_lost: suspend, overload: retry, "
                 "default: skip_unit, retries: 3}\n")
    assert plan.on_fault.action("link_lost") == "suspend"
    assert plan.on_fault.action("overload") == "retry"
    assert plan.on_fault.max_retries == 3
    for kind in set(FAULT_KINDS) - {"link_lost", "overload"}:
        assert plan.on_fault.action(kind) == "skip_unit"


def test_fault_policy_defaults_to_abort():
    plan = _plan("steps: [home]\n")
    assert all(plan.on_fault.action(k) == "abort" for k in FAULT_KINDS)


def test_interlocks_in_si():
    plan = _plan("steps: [home]\ninterlocks: {accel_rms: {min: 0.1 g, max: 0.5 g}, "
                 "lid_jump: 0.5 mm, settle: 1 min, hysteresis: 20 %}\n")
    i = plan.interlocks
    assert i.accel_rms_min_m_s2 == pytest.approx(0.1 * 9.80665)
    assert i.accel_rms_max_m_s2 == pytest.approx(0.5 * 9.80665)
    assert i.lid_jump_m == pytest.approx(5e-4)
    assert i.settle_s == 60 and i.hysteresis == pytest.approx(0.2)


def test_resume_names_a_prepare_step():
    plan = _plan("steps:\n  - prepare: {vibration: 50 %, duration: 1 min}\n"
                 "  - prepare: {name: full, vibration: 100 %, duration: 4 h}\n"
                 "resume: {reprepare_after_idle: 30 min, prepare: full}\n")
    assert plan.resume.reprepare_after_idle_s == 1800
    assert plan.resume.prepare.duration_s == 4 * 3600
    assert plan.resume.prepare_unit == plan.units[1].id == "u0001-full"


def test_resume_defaults_to_the_first_prepare_and_never():
    plan = _plan("steps:\n  - tare\n  - prepare: {vibration: 50 %, duration: 1 min}\n")
    assert plan.resume.reprepare_after_idle_s is None
    assert plan.resume.prepare_unit == plan.units[1].id


def test_record_defaults_merge_builtin_then_protocol_then_step():
    plan = _plan("record: {pull: {lid: off, accelerometer: {stats: 2 s}}}\nsteps:\n"
                 "  - pull: {vibration: 0 %, velocity: 10 um/s, distance: 1 mm, "
                 "record: {force: raw}}\n"
                 "  - pull: {vibration: 0 %, velocity: 10 um/s, distance: 1 mm, return: true}\n")
    first, second = (u.steps[0] for u in plan.units)
    # "raw" is every sample at the rate the hardware runs (the DAQ may coerce the request)
    assert first.record == {"force": Record("raw"), "lid": Record("off"),
                            "accel": Record("stats", interval_s=2.0)}
    assert second.record["force"] == Record("auto")


def test_shorthands_and_wait_without_vibration():
    plan = _plan("attended: true\nsteps:\n  - tare\n  - home\n  - operator: glue the bead\n"
                 "  - wait: {duration: 5 min}\n")
    assert [u.id for u in plan.units] == ["u0000-tare", "u0001-home", "u0002-operator",
                                          "u0003-wait"]
    assert plan.units[2].steps[0].message == "glue the bead"
    wait = plan.units[3].steps[0]
    assert isinstance(wait, Wait) and wait.vibration is None and wait.duration_s == 300


def test_plan_records_text_and_hash():
    text = "protocol: p\nsteps: [home]\n"
    plan = loads_protocol(text, "p.yaml", rig=LAB)
    assert plan.text == text and plan.sha256 == hashlib.sha256(text.encode()).hexdigest()
    assert plan.rig_path == LAB.path


def test_no_rig_is_a_warning_and_skips_the_rig_checks():
    # 15 Vpp: beyond the lab generator's 10 Vpp (a rig check), within any 33522B's 20
    plan = loads_protocol("protocol: p\nsteps:\n  - prepare: {vibration: 15 Vpp, "
                          "duration: 1 min}\n", "p.yaml")
    assert any("no rig config" in w for w in plan.warnings)
    assert plan.rig_path is None


def test_resume_after_crash_is_resume_or_wait_with_its_line():
    from rig.protocol import ProtocolError, loads_protocol

    base = (Path(__file__).resolve().parent.parent / "protocols" / "demo.yaml").read_text()
    path = Path(__file__).resolve().parent.parent / "protocols" / "demo.yaml"
    assert loads_protocol(base, path).resume.after_crash is None
    plan = loads_protocol(base + "resume: {after_crash: wait}\n", path)
    assert plan.resume.after_crash == "wait"
    with pytest.raises(ProtocolError) as err:
        loads_protocol(base + "resume: {after_crash: later}\n", path)
    line = len(base.splitlines()) + 1
    assert f"demo.yaml:{line} resume.after_crash" in str(err.value) and "later" in str(err.value)
