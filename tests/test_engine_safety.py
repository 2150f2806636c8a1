"""Safe for a person, watched in every phase, nothing lost: checked against what the
simulated instruments themselves report and deliver."""

from __future__ import annotations

import threading
import time

import h5py
from enginekit import SIM_RIG, Delivered, protocol, run, stored

from rig.storage.schema import (
    Channel,
    Events,
    attempt_path,
    channel_name,
    fault_channel,
    phase_prefix,
)

ATTENDED = """
protocol: attended
rig: {rig}
attended: true
steps:
  - prepare: {{vibration: 100 %, duration: 20 s}}
  - operator: {{message: glue the 2 mm bead on the wire}}
  - tare: {{}}
  - pull: {{intruder: {{bead: 2 mm}}, vibration: 0 %, velocity: 2 mm/s, distance: 2 mm,
           return: true}}
interlocks: {{settle: 5 s}}
"""


def test_the_drive_is_off_and_the_stage_at_rest_while_the_operator_acts(tmp_path):
    seen = {}

    def look(sim, engine, kind, message, data):
        if kind == "operator":  # told right before the operator is asked
            seen["outputs"] = [sim.fgen.channel_state(n).output_on for n in (1, 2)]
            t, _, v, a, _ = sim.axis.segments[-1]
            seen["stage"] = (v, a, t <= sim.clock.now())
            seen["prompt_safety"] = engine.progress.safety
            seen["message"] = message

    res = run(protocol(tmp_path, ATTENDED.format(rig=SIM_RIG)), on_event=look)
    assert res.outcome.status == "done", res.outcome.reason
    assert seen["outputs"] == [False, False]
    assert seen["stage"] == (0.0, 0.0, True)
    assert "drive off" in seen["prompt_safety"] and "stage at rest" in seen["prompt_safety"]
    kinds = res.kinds()
    i = kinds.index("operator_confirmed")
    # The drive comes back only after the confirmation, then settles before the tare.
    assert "drive" in kinds[i:] and kinds.index("drive_settled", i) < kinds.index("tare")
    back = next(d for k, _, d in res.events[i:] if k == "drive")
    assert back["output_on"] == 1 and back["amplitude_vpp"] > 0
    with h5py.File(res.paths.run_file, "r") as f:
        events = [m.decode() for m in f[Events.at(Events.MESSAGE)][:]]
    assert any("read back: outputs 1, 2 OFF" in m for m in events)


LINK = """
protocol: link
rig: {rig}
steps:
  - prepare: {{vibration: 100 %, duration: 10 s}}
  - pull: {{vibration: 50 %, velocity: 2 mm/s, distance: 2 mm, return: true}}
on_fault: {{link_lost: suspend, default: abort}}
"""


def test_an_abort_while_suspended_on_a_lost_link_is_safe_at_once_and_says_what_is_not(
        tmp_path):
    timing = {}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message:
            sim.drop_generator_link()  # left down: the generator stays as it was (ON)
        elif kind == "suspended":
            def later():
                timing["abort"] = time.monotonic()
                engine.request_abort("SIGTERM received")
            # well into the suspension's back-off (0.05, 0.2, 1, 5, 30 s between probes)
            threading.Timer(1.5, later).start()
        elif kind == "state" and data.get("new") == "idle":
            timing["idle"] = time.monotonic()
            timing["outputs"] = [sim.fgen.channel_state(n).output_on for n in (1, 2)]

    res = run(protocol(tmp_path, LINK.format(rig=SIM_RIG)), on_event=inject)
    assert res.outcome.status == "interrupted"
    # No uninterruptible sleep: the abort is acted on at once and the safe state is
    # bounded (a 5 s back-off sleep used to run to its end first).
    assert timing["idle"] - timing["abort"] < 3.0
    assert timing["outputs"] == [True, True]  # the world: nobody could switch them off
    unsafe = [c for c in res.outcome.safety if not c.confirmed]
    assert [c.instrument for c in unsafe] == ["generator"]
    assert "last reported: outputs ON" in unsafe[0].detail
    with h5py.File(res.paths.run_file, "r") as f:
        kinds = [k.decode() for k in f[Events.at(Events.KIND_FIELD)][:]]
        messages = [m.decode() for m in f[Events.at(Events.MESSAGE)][:]]
    assert kinds[-1] == "safe_state"
    assert "NOT confirmed safe" in messages[-1] and "generator" in messages[-1]
    assert not any("generator outputs off" in m for m in messages[-5:])


RAW = """
protocol: raw
rig: {rig}
steps:
  - prepare: {{vibration: 100 %, duration: 2 min, record: {{force: raw, lid: raw}}}}
  - tare: {{}}
  - pull: {{vibration: 0 %, velocity: 2 mm/s, distance: 3 mm, return: true, settle: 2 s,
           record: {{force: raw, lid: raw}}}}
  - pull: {{vibration: 0 %, velocity: 2 mm/s, distance: 3 mm, return: true,
           record: {{force: raw, lid: raw}}}}
on_fault: {{overload: skip_unit, default: abort}}
"""


def _watch_phase(phase: str, act):
    """An on_event hook that calls ``act(sim)`` at the first block of ``phase``."""
    state = {"armed": False, "done": False}

    def hook(sim, engine, kind, message, data):
        if engine is None or state["armed"]:
            return
        state["armed"] = True

        def block(name, blk):
            if name == phase and not state["done"]:
                state["done"] = True
                act(sim)

        engine.add_block_listener(block)
    return hook


def test_an_overload_on_the_return_is_caught_and_every_delivered_sample_stored(tmp_path):
    counter = {}

    def hook(sim, engine, kind, message, data):
        if "c" not in counter:
            counter["c"] = Delivered(sim)
        if kind == "fault":
            sim.clear_overload()
        inject(sim, engine, kind, message, data)

    inject = _watch_phase("return", lambda sim: sim.overload_force(20.0))  # beyond range
    res = run(protocol(tmp_path, RAW.format(rig=SIM_RIG)), on_event=hook)
    assert res.outcome.status == "done", res.outcome.reason
    faults = [d for k, _, d in res.events if k == "fault"]
    assert [f["fault"] for f in faults] == ["overload"]
    delivered = counter["c"].counts
    assert delivered["force"] == stored(res.paths.run_file, "_force")
    assert delivered["lid"] == stored(res.paths.run_file, "_lid")


def test_a_tension_overload_in_a_preparation_or_a_tare_is_a_fault(tmp_path):
    for phase in ("prepare", "tare"):
        hook = _watch_phase(phase, lambda sim: sim.overload_force(3.5))  # > (M2-M1) g
        res = run(protocol(tmp_path, RAW.format(rig=SIM_RIG), name=f"{phase}.yaml"),
                  on_event=hook, out=tmp_path / phase)
        faults = [(d["fault"], d["unit_id"]) for k, _, d in res.events if k == "fault"]
        assert faults and faults[0][0] == "overload", phase
        assert phase in faults[0][1], phase


WATCHED = """
protocol: watched
rig: {rig}
steps:
  - prepare: {{vibration: 100 %, duration: 10 min}}
  - tare: {{}}
on_fault: {{overload: skip_unit, default: abort}}
"""


def test_a_preparation_that_stores_no_force_still_watches_the_tension(tmp_path):
    # The force is then read as a monitor (its most recent second of each block):
    # an overload is caught, and the reading that tripped is kept as evidence.
    hook = _watch_phase("prepare", lambda sim: sim.overload_force(3.5))
    res = run(protocol(tmp_path, WATCHED.format(rig=SIM_RIG)), on_event=hook)
    faults = [(d["fault"], d["unit_id"]) for k, _, d in res.events if k == "fault"]
    assert faults and faults[0] == ("overload", "u0000-prepare")
    with h5py.File(res.paths.run_file, "r") as f:
        attempt = f[attempt_path("u0000-prepare", 1)]
        prepare = phase_prefix("prepare")
        assert channel_name(prepare, "force") not in attempt  # the policy stores no force
        evidence = attempt[fault_channel(prepare, "force")]
        assert evidence.attrs[Channel.KIND] == "fault evidence"
        assert evidence.shape[0] == 1613 and evidence[:].min() > 2.94  # one second


def test_a_link_lost_at_the_start_of_the_run_follows_the_policy(tmp_path):
    # The generator does not answer when the run programs it: suspend (the protocol's
    # policy for a lost link), then go on once it answers, as within a unit.
    def inject(sim, engine, kind, message, data):
        if kind == "state" and data.get("old") == "idle":
            sim.drop_generator_link()  # after the instruments were opened
        if kind == "suspended":
            sim.restore_generator_link()

    res = run(protocol(tmp_path, LINK.format(rig=SIM_RIG)), on_event=inject)
    assert res.outcome.status == "done", res.outcome.reason
    faults = [m for k, m, _ in res.events if k == "fault"]
    assert len(faults) == 1 and "at the start of the run" in faults[0]
    assert res.kinds().index("recovered") < res.kinds().index("unit_start")
