"""The daemon's command-line client (`rig.cli.daemon`) against a daemon on the
simulated rig: submit, status, queue, pause, abort, cancel, confirm, clear, logs -f, a
bare resume, the failure policy, and a clear message when no daemon runs."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rig.cli import daemon as client_cmd
from rig.daemon.testing import ROOT, DaemonProcess

QUICK = """\
protocol: quick
seed: 3
steps:
  - sweep:
      over: {velocity: [1 mm/s, 2 mm/s]}
      each:
        - pull: {intruder: wire, distance: 2 mm, settle: 1 s, vibration: 50 %,
                 record: {force: auto, lid: auto}}
"""

ATTENDED = """\
protocol: attended
attended: true
steps:
  - operator: {message: "close the lid"}
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 2 mm, vibration: 0 %}
"""


def rig(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="rig")
    sub = parser.add_subparsers(dest="command", required=True)
    client_cmd.add_parsers(sub)
    return client_cmd.run(parser.parse_args(list(argv)))


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    (root / "quick.yaml").write_text(QUICK)
    (root / "attended.yaml").write_text(ATTENDED)
    d = DaemonProcess(root / "state").start()
    d.protocols = root  # type: ignore[attr-defined]
    old = os.environ.get("SONORIG_STATE_DIR")
    os.environ["SONORIG_STATE_DIR"] = str(d.state_dir)  # the client's default, as in use
    yield d
    if old is None:
        os.environ.pop("SONORIG_STATE_DIR", None)
    else:
        os.environ["SONORIG_STATE_DIR"] = old
    d.stop()


def test_no_daemon_is_said_clearly(tmp_path, capsys):
    assert rig("status", "--state-dir", str(tmp_path)) == client_cmd.EXIT_NO_DAEMON
    assert "no daemon is running on" in capsys.readouterr().err
    (tmp_path / "daemon.json").write_text('{"url": "http://127.0.0.1:9"}')  # stale
    assert rig("pause", "--state-dir", str(tmp_path)) == client_cmd.EXIT_REFUSED
    assert "no token readable" in capsys.readouterr().err
    (tmp_path / "token").write_text("t")
    assert rig("pause", "--state-dir", str(tmp_path)) == client_cmd.EXIT_NO_DAEMON
    err = capsys.readouterr().err
    assert "no daemon answers at http://127.0.0.1:9" in err


def test_submit_status_queue_logs(daemon, capsys):
    capsys.readouterr()
    assert rig("submit", str(daemon.protocols / "quick.yaml")) == 0
    out = capsys.readouterr().out
    assert "queued: quick (2 units" in out
    jid = int(out.split()[1])
    assert rig("status") == 0
    out = capsys.readouterr().out
    assert out.startswith("daemon http://127.0.0.1:") and "simulated rig" in out
    assert "state " in out and "queue " in out
    daemon.wait_job(jid, ("done",))
    assert rig("queue") == 0
    out = capsys.readouterr().out
    assert f"{jid:>4} done" in out and "quick" in out
    assert rig("logs", "-n", "200") == 0
    out = capsys.readouterr().out
    assert f"job {jid} submit" in out and f"job {jid} end: job {jid} done" in out
    assert rig("status", "--json") == 0
    assert '"queue_state": "running"' in capsys.readouterr().out


def test_submit_invalid_protocol(daemon, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("protocol: bad\nsteps:\n  - tare: {duration: soon}\n")
    assert rig("submit", str(bad)) == client_cmd.EXIT_INVALID
    err = capsys.readouterr().err
    assert "invalid protocol" in err and f"{bad}:3 steps[0].tare.duration" in err


def test_refusals_are_explained(daemon, capsys):
    capsys.readouterr()
    assert rig("abort") == client_cmd.EXIT_REFUSED
    assert "no job is running" in capsys.readouterr().err
    assert rig("confirm") == client_cmd.EXIT_REFUSED
    assert "no operator step" in capsys.readouterr().err
    assert rig("cancel", "424242") == client_cmd.EXIT_REFUSED
    assert "no job 424242" in capsys.readouterr().err
    assert rig("clear") == client_cmd.EXIT_REFUSED


def test_confirm_then_pause_cancel_resume(daemon, capsys):
    capsys.readouterr()
    assert rig("submit", str(daemon.protocols / "attended.yaml")) == 0
    jid = int(capsys.readouterr().out.split()[1])
    daemon.wait(lambda s: s["prompt"], what="the operator prompt")
    assert rig("status") == 0
    assert "OPERATOR (prompt" in capsys.readouterr().out
    assert rig("pause") == 0  # held: the next job waits
    assert f"job {jid} pauses at its next unit boundary" in capsys.readouterr().out
    assert rig("submit", str(daemon.protocols / "quick.yaml")) == 0
    queued = int(capsys.readouterr().out.split()[1])
    assert rig("confirm") == 0
    assert "close the lid" in capsys.readouterr().out
    # the pause takes effect at the boundary after the confirmed operator unit
    daemon.wait(lambda s: s["state"] == "paused", what="paused after the operator step")
    assert daemon.job(queued)["status"] == "queued"
    assert rig("cancel", str(queued)) == 0
    assert f"job {queued} cancelled" in capsys.readouterr().out
    assert client_cmd.resume_daemon(argparse.Namespace()) == 0
    assert f"the queue runs; job {jid} resumes" in capsys.readouterr().out
    assert daemon.wait_job(jid, ("done", "faulted"))["status"] == "done"
    assert daemon.job(queued)["status"] == "cancelled"


def test_failed_job_stops_the_queue_until_clear(daemon, tmp_path, capsys):
    proto = tmp_path / "changing.yaml"
    proto.write_text(QUICK)
    assert rig("pause") == 0
    assert rig("submit", str(proto)) == 0
    assert rig("submit", str(daemon.protocols / "quick.yaml")) == 0
    ids = [int(line.split()[1]) for line in capsys.readouterr().out.splitlines()
           if line.startswith("job ")]
    proto.write_text(QUICK.replace("seed: 3", "seed: 4"))  # changed after submit: refused
    assert client_cmd.resume_daemon(argparse.Namespace()) == 0
    failed = daemon.wait_job(ids[0], ("faulted", "done"))
    assert failed["status"] == "faulted" and "changed since it was submitted" in failed["reason"]
    s = daemon.wait(lambda s: s["queue_state"] == "faulted" and s, what="queue stopped")
    assert s["fault_job"] == ids[0]
    assert daemon.job(ids[1])["status"] == "queued"
    capsys.readouterr()
    assert rig("status") == 0
    assert f"FAULT: job {ids[0]}" in capsys.readouterr().out
    assert rig("clear") == 0
    assert daemon.wait_job(ids[1], ("done", "faulted"))["status"] == "done"


def test_logs_follow_until_the_daemon_stops(daemon):
    """The last test of the module: it stops the module's daemon."""
    d = daemon
    env = dict(os.environ, PYTHONPATH=str(ROOT), SONORIG_STATE_DIR=str(d.state_dir))
    code = ("import argparse, sys; from rig.cli import daemon as c; "
            "p = argparse.ArgumentParser(); s = p.add_subparsers(dest='command'); "
            "c.add_parsers(s); sys.exit(c.run(p.parse_args(['logs', '-f'])))")
    follower = subprocess.Popen([sys.executable, "-c", code], env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        job = d.client.post("/api/jobs", {"protocol": str(d.protocols / "quick.yaml")})
        d.wait_job(job["id"], ("done",))
        time.sleep(1.0)  # the follower polls every 0.5 s: let it print the end
        d.stop()
        out, err = follower.communicate(timeout=30)
    finally:
        if follower.poll() is None:
            follower.kill()
    assert follower.returncode == client_cmd.EXIT_NO_DAEMON, (out, err)
    assert f"job {job['id']} end: job {job['id']} done" in out
    assert "the daemon stopped" in err
    assert Path(d.state_dir / "daemon.json").exists() is False
