"""The daemon's pieces in-process: the SQLite state survives a reopen, the token file is
private and stable, the event fan-out never blocks on a slow subscriber, the recovery
decision follows the protocol, loopback detection, and a non-loopback bind warns."""

from __future__ import annotations

import json
import stat
import threading
import time
from types import SimpleNamespace

import h5py
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rig.daemon import token as tokens
from rig.daemon.api import is_loopback
from rig.daemon.recovery import recovery_decision
from rig.daemon.state import StateDB
from rig.daemon.stream import HISTORY, Broadcaster, encode


def test_queue_and_history_survive_a_reopen(tmp_path):
    db = StateDB(tmp_path / "d.sqlite")
    a = db.submit("/p/a.yaml", "a", "0" * 64, {"seed": 1}, units_total=3, estimated_s=9.0)
    b = db.submit("/p/b.yaml", "b", "1" * 64, {})
    db.update(a["id"], status="done", counts={"done": 3})
    db.update(b["id"], status="waiting", resume=1, run_file="/r/b.h5")
    db.log("submit", "hello", a["id"])
    db.set_setting("held", "1")
    db.close()
    db = StateDB(tmp_path / "d.sqlite")
    assert db.job(a["id"])["counts"] == {"done": 3} and db.job(a["id"])["options"] == {"seed": 1}
    assert db.job(b["id"])["resume"] is True and db.job(b["id"])["run_file"] == "/r/b.h5"
    assert db.setting("held") == "1"
    assert [e["message"] for e in db.logs()] == ["hello"]
    assert db.job(999) is None


def test_interrupted_runs_go_first(tmp_path):
    db = StateDB(tmp_path / "d.sqlite")
    first = db.submit("/p/1.yaml", "one", "0" * 64, {})
    second = db.submit("/p/2.yaml", "two", "0" * 64, {})
    assert db.next_queued()["id"] == first["id"]
    db.update(second["id"], resume=1)
    assert db.next_queued()["id"] == second["id"]
    assert db.transition(second["id"], ("queued",), status="cancelled")
    assert not db.transition(second["id"], ("queued",), status="running")
    assert db.next_queued()["id"] == first["id"]


def test_token_is_private_and_kept(tmp_path):
    t = tokens.load_or_create(tmp_path)
    path = tokens.token_path(tmp_path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert tokens.load_or_create(tmp_path) == t == tokens.read(tmp_path)
    path.chmod(0o644)  # someone loosened it: tightened again at the next start
    assert tokens.load_or_create(tmp_path) == t
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert tokens.matches(t, t) and not tokens.matches(t + "x", t)
    assert not tokens.matches(None, t)
    other = tmp_path / "other"
    other.mkdir()
    assert tokens.load_or_create(other) != t


def test_a_stalled_subscriber_never_blocks_publish():
    bus = Broadcaster(queue_max=8)
    stalled = bus.subscribe()  # never read
    live = bus.subscribe()
    got: list[bytes] = []
    stop = threading.Event()

    def reader() -> None:
        while not stop.is_set():
            try:
                got.append(live.queue.get(timeout=0.1))
            except Exception:
                continue

    th = threading.Thread(target=reader)
    th.start()
    t0 = time.perf_counter()
    n = 5000
    for i in range(n):
        bus.publish("sample", {"t_s": float(i)})
    elapsed = time.perf_counter() - t0
    stop.set()
    th.join()
    assert stalled.dropped > 0 and stalled.queue.qsize() == stalled.queue.maxsize
    assert bus.published == n
    assert elapsed < 2.0  # about 10 us per event: nothing waited on the stalled queue
    # a late subscriber gets a bounded replay, never the whole history
    late = bus.subscribe()
    assert late.queue.qsize() == HISTORY


def test_replay_keeps_events_and_clear_run_forgets_traces():
    bus = Broadcaster()
    bus.publish("event", {"kind": "fault"})
    bus.publish("sample", {"t_s": 1.0})
    bus.publish("point", {"velocity_m_s": 1e-5})
    bus.publish("status", {"state": "idle"})
    assert bus.subscribe().queue.qsize() == 3  # status is sent fresh, never replayed
    bus.clear_run()
    assert bus.subscribe().queue.qsize() == 1


@settings(derandomize=True, max_examples=100)
@given(st.sampled_from(["status", "sample", "event"]),
       st.dictionaries(st.text(), st.one_of(st.text(), st.floats(allow_nan=False),
                                            st.integers(), st.none())))
def test_sse_frames_round_trip(kind, data):
    frame = encode(kind, data).decode()
    assert frame.endswith("\n\n") and frame.count("\n") == 3  # one data line, no breaks
    head, body = frame[:-2].split("\n")
    assert head == f"event: {kind}" and json.loads(body[len("data: "):]) == data


@pytest.mark.parametrize(("after_crash", "attended", "decision"), [
    (None, False, "resume"), (None, True, "wait"), ("wait", False, "wait"),
    ("resume", True, "resume")])
def test_recovery_decision(after_crash, attended, decision):
    plan = SimpleNamespace(attended=attended,
                           resume=SimpleNamespace(after_crash=after_crash))
    got, why = recovery_decision(plan)
    assert got == decision and why


@pytest.mark.parametrize(("host", "loop"), [
    ("127.0.0.1", True), ("127.3.4.5", True), ("::1", True), ("0.0.0.0", False),
    ("192.168.1.10", False), ("::", False), ("example.org", False)])
def test_is_loopback(host, loop):
    assert is_loopback(host) is loop


def _worker(tmp_path):
    from rig.daemon.worker import Worker

    rig = SimpleNamespace(config=None, validation=None, mount=None, sim_flag=True,
                          sim_seed=0, description="stub")
    return Worker(StateDB(tmp_path / "w.sqlite"), rig, Broadcaster(), tmp_path / "runs")


def test_faults_and_suspensions_reach_status_log_and_stream(tmp_path):
    w = _worker(tmp_path)
    sub = w.bus.subscribe()
    w.feed.on_event("fault", "overload: 12 N; policy: skip_unit", {"t_s": 3.0, "kind": "overload"})
    w.feed.on_event("suspended", "suspended on link_lost", {"t_s": 4.0})
    w.feed.on_event("drive", "drive 5 Vpp", {"t_s": 4.5})
    s = w.status()
    assert [f["kind"] for f in s["recent_faults"]] == ["fault", "suspended"]
    assert [e["kind"] for e in w.db.logs()] == ["fault", "suspended"]  # drive: stream only
    frames = [sub.queue.get_nowait().decode() for _ in range(sub.queue.qsize())]
    assert sum(f.startswith("event: event") and "overload: 12 N" in f for f in frames) == 1
    assert any('"drive"' in f for f in frames)


def test_operator_step_blocks_until_confirmed_or_aborted(tmp_path):
    from rig.daemon.controls import Refused
    from rig.engine.executor import Interrupted

    w = _worker(tmp_path)
    result: list[object] = []

    def engine_thread() -> None:
        try:
            w.prompts.ask("glue the bead")
            result.append("confirmed")
        except Interrupted as exc:
            result.append(exc)

    th = threading.Thread(target=engine_thread)
    th.start()
    while w.prompt is None:  # bounded by the thread starting
        time.sleep(0.001)
    with pytest.raises(Refused):
        w.confirm(w.prompt["id"] + 1)
    assert th.is_alive()
    assert "glue the bead" in w.confirm(w.prompt["id"])
    th.join(5)
    assert result == ["confirmed"] and w.prompt is None
    # an abort while the operator is asked ends the step as an interruption
    th = threading.Thread(target=engine_thread)
    th.start()
    while w.prompt is None:
        time.sleep(0.001)
    from rig.engine.runner import Progress
    from rig.engine.states import State

    w.current.engine = SimpleNamespace(request_abort=lambda reason: True,
                                       progress=Progress(), state=State.RUNNING)
    w.current.job_id = 1
    w.abort("operator walked away")
    th.join(5)
    assert isinstance(result[-1], Interrupted) and "walked away" in str(result[-1])
    assert w.held


def test_a_finished_pull_is_shown_with_the_engines_mean_force(tmp_path):
    """The mu_eff point reads the engine's progress (its late mean force of the pull
    that just ended), and a unit that ended no pull gives none."""
    from rig.engine.runner import Progress

    w = _worker(tmp_path)
    sub = w.bus.subscribe()
    unit = SimpleNamespace(id="u1", params={"velocity_m_s": 1e-3, "vibration": "50 %",
                                            "intruder": "wire"})
    home = SimpleNamespace(id="u0", params={})
    progress = Progress(last_pull_force_n=0.25, last_pull_unit_id="u1")
    w.current.engine = SimpleNamespace(progress=progress, plan=SimpleNamespace(
        units=[home, unit]), state=SimpleNamespace(value="running"))
    w.feed.on_event("unit_end", "u0 attempt 1: done", {"unit_id": "u0", "status": "done"})
    w.feed.on_event("unit_end", "u1 attempt 1: done", {"unit_id": "u1", "status": "done"})
    frames = [sub.queue.get_nowait().decode() for _ in range(sub.queue.qsize())]
    points = [json.loads(f.split("data: ", 1)[1]) for f in frames
              if f.startswith("event: point")]
    assert points == [{"unit_id": "u1", "velocity_m_s": 1e-3, "force_n": 0.25,
                       "vibration": "50 %", "intruder": "wire"}]


TWO_PULLS = """\
protocol: judged
seed: 1
steps:
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 10 mm, vibration: 100 %,
           return: true, record: {force: raw}}
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 1.5 mm, vibration: 100 %,
           return: true, record: {force: raw}}
"""


def test_the_dashboard_s_points_are_judged_by_the_report_s_rule(tmp_path):
    """A finished pull's point carries the report's verdict, read back from the run file
    the engine writes: a 10 mm pull is steady, a 1.5 mm one is not (the dashboard draws
    it hollow and grey); its mu_eff is the report's, not the quick look's."""
    from rig.cli import main
    from rig.report.runs import Options, load_campaign
    from rig.storage import RunFile

    proto = tmp_path / "judged.yaml"
    proto.write_text(TWO_PULLS)
    assert main(["run", str(proto), "--sim", "--out", str(tmp_path / "runs")]) == 0
    (run,) = (tmp_path / "runs").glob("judged-*.h5")
    campaign = load_campaign([run], Options())
    report = {r.unit_id: r for r in campaign.pulls}
    short = next(g.unit_id for g in campaign.gaps) if len(report) < 2 else None
    w = _worker(tmp_path)
    with h5py.File(run, "r") as h5:  # the writer's handle, read-only here
        eng = SimpleNamespace(run_file=RunFile(run, h5, "gzip"))
        uids = sorted({*report, *([short] if short else [])})
        verdicts = {u: w.feed._judged(eng, u) for u in uids}
    long_uid, short_uid = uids
    assert verdicts[long_uid]["judged"] and verdicts[long_uid]["steady"] is True
    assert verdicts[long_uid]["mu_eff"] == pytest.approx(report[long_uid].mu_eff, rel=1e-9)
    assert verdicts[short_uid]["judged"] and verdicts[short_uid]["steady"] is False
    if short_uid in report:
        assert report[short_uid].steady is False
    assert w.feed._judged(SimpleNamespace(run_file=None), long_uid) == {"judged": False}
