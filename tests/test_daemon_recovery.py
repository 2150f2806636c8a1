"""kill -9 the daemon in the middle of a run, start it again: the rig is put in its safe
state, the interrupted run is found through its journal and resumed (unattended) or left
waiting for ``rig resume`` (attended), the decision journalled before anything moves, and
every sample on disk at the kill is still there, unchanged, after the resumed run."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from rig.cli import daemon as client_cmd
from rig.daemon.testing import DaemonProcess
from rig.storage import Journal, open_run
from rig.storage.schema import Attempt, Entry, Units, unit_path

CRASH = """\
protocol: crash
seed: 11
{attended}
steps:
  - sweep:
      over: {{velocity: [20 um/s, 24 um/s, 28 um/s, 32 um/s, 36 um/s, 40 um/s, 44 um/s]}}
      each:
        - pull: {{intruder: wire, distance: 1.5 mm, settle: 1 s, vibration: 50 %,
                 record: {{force: raw, lid: auto}}}}
"""


def datasets(path) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    with open_run(path) as f:
        def visit(name, obj):
            if hasattr(obj, "shape") and ("/" + name).startswith(Units.PATH + "/"):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def kill_mid_run(d: DaemonProcess, job_id: int) -> None:
    d.wait(lambda s: s["job"] and s["job"]["id"] == job_id and s["progress"]
           and s["progress"]["units_done"] >= 2, what="two units done")
    d.kill9()


def journal_of(job: dict) -> Journal:
    run = job["run_file"]
    return Journal(run[: -len(".h5")] + ".journal.jsonl")


def assert_kept(before: dict[str, np.ndarray], after: dict[str, np.ndarray]) -> None:
    assert before, "nothing was on disk at the kill"
    for name, old in before.items():
        assert name in after, name
        new = after[name]
        if old.shape == ():
            continue
        assert new.shape[0] >= old.shape[0], name
        np.testing.assert_array_equal(new[: old.shape[0]], old, err_msg=name)


@pytest.fixture
def protocols(tmp_path):
    unattended = tmp_path / "crash.yaml"
    unattended.write_text(CRASH.format(attended="attended: false"))
    attended = tmp_path / "crash-attended.yaml"
    attended.write_text(CRASH.format(attended="attended: true"))
    return unattended, attended


def run_file_of(state, job_id: int) -> str:
    """The job's run file, from the queue's database (no daemon runs)."""
    from rig.daemon.state import StateDB

    db = StateDB(state / "daemon.sqlite")
    try:
        return db.job(job_id)["run_file"]
    finally:
        db.close()


def test_kill9_then_restart_resumes_or_waits_as_the_policy_says(tmp_path, protocols):
    unattended, attended = protocols
    state = tmp_path / "state"

    # --- unattended: the restarted daemon resumes the run by itself --------------------
    d = DaemonProcess(state).start()
    jid = d.client.post("/api/jobs", {"protocol": str(unattended)})["id"]
    kill_mid_run(d, jid)
    before = datasets(run_file_of(state, jid))
    d2 = DaemonProcess(state, log=d.log_path).start()
    try:
        job = d2.wait_job(jid, ("done", "faulted", "waiting"), timeout=60)
        assert job["status"] == "done", job
        records = journal_of(job).records()
        kinds = [r.get("event") for r in records]
        recovery = kinds.index("daemon_recovery")
        assert records[recovery]["decision"] == "resume"
        assert "unattended" in records[recovery]["why"]
        assert kinds.index("run_resumed") > recovery  # decided before anything moved
        assert kinds.count("run_started") == 1
        done = journal_of(job).done()
        assert len(done) == 7
        logs = [e["kind"] for e in d2.client.get("/api/logs?limit=1000")["entries"]]
        restart = len(logs) - 1 - logs[::-1].index("daemon_start")
        assert logs[restart + 1] == "recovery" and "start" in logs[restart + 2:]
        with open_run(job["run_file"]) as f:
            assert f[Entry.PATH].attrs[Entry.STATUS] == "done"
            for uid in done:
                statuses = [g.attrs.get(Attempt.STATUS) for g in f[unit_path(uid)].values()]
                assert statuses.count("done") == 1, (uid, statuses)
        assert_kept(before, datasets(job["run_file"]))

        # --- attended: the restarted daemon waits for `rig continue` ---------------------
        jid2 = d2.client.post("/api/jobs", {"protocol": str(attended)})["id"]
        kill_mid_run(d2, jid2)
    finally:
        d2.stop()
    run_file = run_file_of(state, jid2)
    before = datasets(run_file)
    d3 = DaemonProcess(state, log=d.log_path).start()
    try:
        waiting = d3.job(jid2)
        assert waiting["status"] == "waiting", waiting
        s = d3.status()
        assert s["state"] == "idle" and s["waiting"] == 1
        records = journal_of(waiting).records()
        assert records[-1]["event"] == "daemon_recovery"
        assert records[-1]["decision"] == "wait" and "attended" in records[-1]["why"]
        assert [r["event"] for r in records].count("run_resumed") == 0
        assert datasets(run_file).keys() == before.keys()  # nothing moved, nothing written
        assert client_cmd.resume_daemon(argparse.Namespace(state_dir=state)) == 0
        job2 = d3.wait_job(jid2, ("done", "faulted"), timeout=60)
        assert job2["status"] == "done", job2
        assert len(journal_of(job2).done()) == 7
        assert_kept(before, datasets(run_file))

        # --- SIGTERM mid-run: a clean stop in the safe state, resumable ----------------
        jid3 = d3.client.post("/api/jobs", {"protocol": str(unattended)})["id"]
        d3.wait(lambda s: s["progress"] and s["progress"]["units_done"] >= 1,
                what="a unit done")
    finally:
        assert d3.stop() == 0
    log = d3.log_text()
    assert "daemon stopping (SIGTERM)" in log and log.rstrip().endswith("stopped")
    from rig.daemon.state import StateDB

    db = StateDB(state / "daemon.sqlite")
    try:
        job3 = db.job(jid3)
    finally:
        db.close()
    assert job3["status"] == "interrupted" and job3["resume"], job3
    ends = [r for r in journal_of(job3).records() if r.get("event") == "run_end"]
    assert ends[-1]["status"] == "interrupted"
    assert "SIGTERM" in ends[-1]["reason"]
