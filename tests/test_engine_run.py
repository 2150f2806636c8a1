"""The engine end to end on the simulated rig: records, faults, policies, resume."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from enginekit import protocol, run

from rig.storage import Journal
from rig.storage.schema import PULL_FORCE, Attempt, Channel, Protocol, Units, attempt_name


def units_of(path):
    with h5py.File(path, "r") as f:
        out = {}
        for uid, g in f[Units.PATH].items():
            out[uid] = {a: dict(g[a].attrs) | {"datasets": sorted(g[a].keys())} for a in g}
        return out


def test_a_protocol_runs_every_unit_and_records_the_physics(tmp_path):
    res = run(protocol(tmp_path))
    assert res.outcome.status == "done" and res.outcome.exit_code == 0
    units = units_of(res.paths.run_file)
    assert len(units) == 6
    assert all(a[attempt_name(1)][Attempt.STATUS] == "done" for a in units.values())
    means = {}
    with h5py.File(res.paths.run_file, "r") as f:
        assert f[Protocol.at(Protocol.DATA)][()].decode().startswith("\nprotocol: fast")
        for uid, g in f[Units.PATH].items():
            a = g[attempt_name(1)]
            if PULL_FORCE in a:
                force = a[PULL_FORCE]
                assert force.attrs[Channel.UNITS] == "N"
                assert force.attrs[Channel.RATE_HZ] > 0
                means[uid] = float(np.mean(force[len(force) // 2:]))
    assert len(means) == 4
    # The packing couples vibration to drag: at 1 mm/s vibration lowers the force.
    slow = {k: v for k, v in means.items() if "v1000ums" in k}
    (quiet,) = [v for k, v in slow.items() if "vib0pct" in k]
    (shaken,) = [v for k, v in slow.items() if "vib100pct" in k]
    assert shaken < 0.8 * quiet
    assert Journal(res.paths.journal).done() == set(units)


def test_an_overload_skips_the_unit_and_the_run_goes_on(tmp_path):
    state = {"pulls": 0}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message:
            state["pulls"] += 1
            if state["pulls"] == 2:
                sim.overload_force(5.0)  # past (M2 - M1) g = 2.94 N
            else:
                sim.clear_overload()

    res = run(protocol(tmp_path, policy="overload: skip_unit, default: abort"),
              on_event=inject)
    assert res.outcome.status == "done"
    assert res.outcome.counts["skipped"] == 1 and res.outcome.counts["done"] == 5
    faults = [d for k, _, d in res.events if k == "fault"]
    assert [f["fault"] for f in faults] == ["overload"]
    skipped = [r["unit"] for r in Journal(res.paths.journal).records()
               if r.get("event") == "unit_skipped"]
    assert len(skipped) == 1
    first = units_of(res.paths.run_file)[skipped[0]][attempt_name(1)]
    assert first[Attempt.STATUS] == "failed: overload"


def test_a_lost_generator_link_suspends_then_the_unit_runs_again(tmp_path):
    state = {"dropped": False}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and not state["dropped"]:
            state["dropped"] = True
            sim.drop_generator_link()
        elif kind == "suspended":
            sim.restore_generator_link()

    res = run(protocol(tmp_path, policy="link_lost: suspend, default: abort"),
              on_event=inject)
    assert res.outcome.status == "done", res.outcome.reason
    assert res.outcome.counts["suspensions"] == 1
    kinds = res.kinds()
    assert kinds.index("suspended") < kinds.index("recovered")
    failed = [uid for uid, a in units_of(res.paths.run_file).items()
              if attempt_name(2) in a]
    assert len(failed) == 1
    a = units_of(res.paths.run_file)[failed[0]]
    assert a[attempt_name(1)][Attempt.STATUS] == "failed: link_lost"
    assert a[attempt_name(2)][Attempt.STATUS] == "done"


def test_a_stalled_stage_aborts_in_the_safe_state(tmp_path):
    seen = {}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and not seen:
            seen["sim"] = sim
            sim.stall_stage()

    res = run(protocol(tmp_path, policy="stage_fault: abort"), on_event=inject)
    assert res.outcome.status == "faulted" and res.outcome.exit_code == 1
    assert "stage_fault" in res.outcome.reason and "stalled" in res.outcome.reason
    sim = seen["sim"]
    assert not sim.fgen.channel_state(1).output_on
    # Stopped: the stage's plan ends at rest, within a deceleration ramp of now.
    t_rest, _, v, a, _ = sim.axis.segments[-1]
    assert (v, a) == (0.0, 0.0) and t_rest - sim.clock.now() < 0.5
    assert res.kinds()[-1] == "safe_state"


def test_retry_runs_a_unit_again_after_a_daq_overflow(tmp_path):
    state = {"n": 0}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message:
            state["n"] += 1
            if state["n"] == 1:
                sim.daq_overflow_next_read()

    res = run(protocol(tmp_path, policy="default: retry"), on_event=inject)
    assert res.outcome.status == "done", res.outcome.reason
    assert res.outcome.counts["retries"] == 1
    faults = [m for k, m, _ in res.events if k == "fault"]
    assert len(faults) == 1 and "samples were lost" in faults[0]


def test_an_interrupted_run_resumes_with_the_first_unit_not_done(tmp_path):
    path = protocol(tmp_path)

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0003"):
            engine.request_abort("SIGINT received")

    first = run(path, on_event=stop)
    assert first.outcome.status == "interrupted" and first.outcome.exit_code == 130
    done_before = Journal(first.paths.journal).done()
    assert "u0003-s1-vib0pct-v3300ums-r1" not in done_before and len(done_before) == 3
    second = run(path, resume_paths=first.paths)
    assert second.outcome.status == "done"
    units = units_of(first.paths.run_file)
    assert Journal(first.paths.journal).done() == set(units)
    u3 = units["u0003-s1-vib0pct-v3300ums-r1"]
    assert u3[attempt_name(1)][Attempt.STATUS] == "interrupted"
    assert u3[attempt_name(2)][Attempt.STATUS] == "done"
    started = [m.split()[0] for k, m, _ in second.events if k == "unit_start"]
    assert started == sorted(set(units) - done_before, key=started.index)
    assert set(started) == set(units) - done_before


def test_pause_happens_between_units_only(tmp_path):
    import threading

    def pause(sim, engine, kind, message, data):
        if kind == "unit_end" and message.startswith("u0001"):
            engine.request_pause()
        if kind == "paused":
            threading.Timer(0.05, engine.request_resume).start()

    res = run(protocol(tmp_path), on_event=pause)
    assert res.outcome.status == "done"
    kinds = res.kinds()
    i = kinds.index("paused")
    assert kinds[i - 2:i] == ["unit_end", "state"] or kinds[i - 1] in ("unit_end", "state")
    nxt = kinds.index("unit_start", i)
    assert "resumed" in kinds[i:nxt]


@pytest.mark.parametrize("bad", ["velocity: [1 mm/s, 9 m/s]"])
def test_an_invalid_protocol_never_starts_the_rig(tmp_path, bad, capsys):
    from rig.cli import main

    text = protocol(tmp_path).read_text().replace("velocity: [1 mm/s, 3.3 mm/s]", bad)
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    code = main(["run", str(p), "--sim", "--out", str(tmp_path / "runs")])
    err = capsys.readouterr().err
    assert code == 2
    assert f"{p}:" in err and "velocity" in err
    assert not (tmp_path / "runs").exists()


def test_a_resume_after_a_long_idle_prepares_again_first(tmp_path):
    import time

    text = (protocol(tmp_path).read_text()
            + "resume: {reprepare_after_idle: 30 min, prepare: first}\n")
    path = protocol(tmp_path, text, name="idle.yaml")

    def stop(sim, engine, kind, message, data):
        if kind == "unit_start" and message.startswith("u0003"):
            engine.request_abort("SIGTERM received")

    first = run(path, on_event=stop)
    assert first.outcome.status == "interrupted"
    soon = run(path, resume_paths=first.paths, on_event=stop,
               wall_clock=lambda: time.time() + 60.0)  # back within 30 min: no new prepare
    assert "reprepare" not in soon.kinds()
    later = run(path, resume_paths=first.paths, wall_clock=lambda: time.time() + 7200.0)
    assert later.outcome.status == "done"
    kinds = later.kinds()
    assert kinds.index("reprepare") < kinds.index("unit_start")
    first_unit = next(m for k, m, _ in later.events if k == "unit_start")
    assert first_unit.startswith("reprepare") and "preparation again" in first_unit
    assert Journal(first.paths.journal).done() == set(units_of(first.paths.run_file)) - {
        "reprepare"}


def test_requests_say_whether_the_run_will_honour_them(tmp_path):
    said: dict[str, bool] = {}

    def ask(sim, engine, kind, message, data):
        if kind == "unit_start" and not said:
            said["pause"] = engine.request_pause()
            said["resume"] = engine.request_resume()  # before the boundary: no pause

    res = run(protocol(tmp_path), on_event=ask)
    assert res.outcome.status == "done" and "paused" not in res.kinds()
    assert said == {"pause": True, "resume": True}
    # the run has ended: a request is refused and changes nothing
    assert res.engine.request_abort("too late") is False
    assert res.engine.request_pause() is False and res.engine.request_resume() is False
    assert res.engine.should_stop() is None
