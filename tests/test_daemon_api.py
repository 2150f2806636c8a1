"""The daemon's HTTP API on the simulated rig: submit, follow, pause/resume/abort,
cancel, confirm; the token; loopback only; 4xx for bad requests; OpenAPI."""

from __future__ import annotations

import http.client
import json
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from rig.daemon.testing import DaemonProcess

QUICK = """\
protocol: quick
seed: 3
steps:
  - home: {}
  - sweep:
      over: {velocity: [1 mm/s, 2 mm/s]}
      each:
        - pull: {intruder: wire, distance: 2 mm, return: true, settle: 1 s, vibration: 50 %,
                 record: {force: auto, lid: auto}}
"""

# About 0.4 s of wall time per unit on the simulated rig: long enough to pause between;
# the test aborts it before its end.
LONG = """\
protocol: long
seed: 5
steps:
  - home: {}
  - sweep:
      over: {velocity: [20 um/s, 25 um/s, 30 um/s, 35 um/s, 40 um/s, 45 um/s, 50 um/s,
                        55 um/s, 60 um/s, 65 um/s, 70 um/s, 75 um/s]}
      each:
        - pull: {intruder: wire, distance: 1.5 mm, return: true, settle: 1 s,
                 vibration: 50 %, record: {force: raw, lid: auto}}
"""

ATTENDED = """\
protocol: attended
attended: true
steps:
  - home: {}
  - operator: {message: "glue the 2 mm bead"}
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 2 mm, return: true, vibration: 0 %}
"""


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    root = tmp_path_factory.mktemp("daemon")
    for name, text in (("quick", QUICK), ("long", LONG), ("attended", ATTENDED)):
        (root / f"{name}.yaml").write_text(text)
    d = DaemonProcess(root / "state")
    d.start()
    d.protocols = root  # type: ignore[attr-defined]
    yield d
    assert d.stop() == 0, d.log_text()
    assert "stopped" in d.log_text()


def call(d: DaemonProcess, method: str, path: str, body: bytes | str | None = None, *,
         token: str | None = None, headers: dict[str, str] | None = None):
    info = d.info
    conn = http.client.HTTPConnection("127.0.0.1", info["port"], timeout=10)
    h = dict(headers or {})
    if token is not None:
        h["Authorization"] = f"Bearer {token}"
    if isinstance(body, str):
        body = body.encode()
    conn.request(method, path, body=body, headers=h)
    r = conn.getresponse()
    raw = r.read()
    conn.close()
    ctype = r.getheader("Content-Type", "")
    return r.status, (json.loads(raw) if "json" in ctype else raw.decode())


def token(d: DaemonProcess) -> str:
    return (d.state_dir / "token").read_text().strip()


def submit(d: DaemonProcess, name: str) -> dict:
    status, job = call(d, "POST", "/api/jobs",
                       json.dumps({"protocol": str(d.protocols / f"{name}.yaml")}),
                       token=token(d))
    assert status == 201, job
    return job


def test_token_file_is_private(daemon):
    mode = stat.S_IMODE((daemon.state_dir / "token").stat().st_mode)
    assert mode == 0o600
    assert len(token(daemon)) >= 32


def test_listens_on_loopback_only(daemon):
    assert daemon.info["host"] == "127.0.0.1"
    # the kernel's view of the daemon's listening socket: bound to 127.0.0.1, not 0.0.0.0
    port = daemon.info["port"]
    hexport = f"{port:04X}"
    lines = [ln.split() for ln in Path("/proc/net/tcp").read_text().splitlines()[1:]]
    listening = [ln[1] for ln in lines if ln[3] == "0A" and ln[1].endswith(":" + hexport)]
    assert listening == ["0100007F:" + hexport], listening
    v6 = Path("/proc/net/tcp6")
    if v6.exists():
        assert not any(ln.split()[1].endswith(":" + hexport) and ln.split()[3] == "0A"
                       for ln in v6.read_text().splitlines()[1:])
    # and nothing answers on this host's other addresses
    for addr in host_addresses():
        with socket.socket() as s, pytest.raises(OSError):
            s.settimeout(1)
            s.connect((addr, port))


def host_addresses() -> list[str]:
    """This host's non-loopback IPv4 addresses."""
    found = set()
    try:
        found |= set(subprocess.run(["hostname", "-I"], capture_output=True, text=True,
                                    timeout=5).stdout.split())
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        found |= {a[4][0] for a in socket.getaddrinfo(socket.gethostname(), None,
                                                      socket.AF_INET)}
    except OSError:
        pass
    return sorted(a for a in found if "." in a and not a.startswith("127."))


def test_another_interface_only_when_asked_with_a_warning(tmp_path):
    addrs = host_addresses()
    if not addrs:
        pytest.skip("this host has no non-loopback IPv4 address to reach the daemon by")
    with DaemonProcess(tmp_path / "state", "--host", "0.0.0.0") as d:
        assert "WARNING" in d.log_text() and "reachable from the network" in d.log_text()
        t = token(d)
        conn = http.client.HTTPConnection(addrs[0], d.info["port"], timeout=10)
        conn.request("GET", "/api/status")
        r = conn.getresponse()
        assert r.status == 401, r.read()  # reads need the token from off this host
        r.read()
        conn.request("GET", "/api/status", headers={"Authorization": f"Bearer {t}"})
        r = conn.getresponse()
        assert r.status == 200 and json.loads(r.read())["state"] == "idle"
        conn.close()


@pytest.mark.parametrize("path", ["/api/pause", "/api/resume", "/api/abort", "/api/confirm",
                                  "/api/clear", "/api/jobs", "/api/jobs/1/cancel",
                                  "/api/jobs/1/resume"])
def test_control_needs_the_token(daemon, path):
    status, body = call(daemon, "POST", path, "{}")
    assert status == 401 and "token" in body["error"]
    status, body = call(daemon, "POST", path, "{}", token="not-the-token")
    assert status == 403
    status, body = call(daemon, "POST", path, "{}",
                        headers={"Authorization": f"Basic {token(daemon)}"})
    assert status == 403


def test_reads_are_open_on_loopback(daemon):
    for path in ("/api/status", "/api/jobs", "/api/logs", "/openapi.json"):
        status, body = call(daemon, "GET", path)
        assert status == 200, (path, body)
    status, html = call(daemon, "GET", "/")
    assert status == 200 and "<canvas" in html


def test_openapi_names_every_route(daemon):
    from rig.daemon.api import ROUTES

    status, spec = call(daemon, "GET", "/openapi.json")
    assert status == 200 and spec["openapi"].startswith("3.")
    for method, pattern, _, control in ROUTES:
        if not pattern.pattern.startswith("/api/"):
            continue
        path = pattern.pattern.replace(r"(\d+)", "{job}").replace("\\", "")
        op = spec["paths"][path][method.lower()]
        assert bool(op.get("security")) == control, path


def test_bad_requests_get_4xx_with_a_message(daemon):
    t = token(daemon)
    cases = [
        ("POST", "/api/jobs", "{not json", 400, "malformed JSON"),
        ("POST", "/api/jobs", "[1, 2]", 400, "JSON object"),
        ("POST", "/api/jobs", "{}", 400, "'protocol'"),
        ("POST", "/api/jobs", json.dumps({"protocol": "rel/p.yaml"}), 400, "absolute"),
        ("POST", "/api/jobs", json.dumps({"protocol": "/nonexistent/p.yaml"}), 422,
         "no such protocol"),
        ("POST", "/api/jobs", json.dumps({"protocol": str(daemon.protocols / "quick.yaml"),
                                          "sede": 1}), 400, "sede"),
        ("POST", "/api/jobs", json.dumps({"protocol": str(daemon.protocols / "quick.yaml"),
                                          "seed": "x"}), 400, "'seed'"),
        ("GET", "/api/jobs/999999", None, 404, "no job 999999"),
        ("POST", "/api/jobs/999999/cancel", "{}", 404, "no job 999999"),
        ("GET", "/api/nothing", None, 404, "no such endpoint"),
        ("DELETE", "/api/status", None, 405, "not allowed"),
        ("POST", "/api/confirm", "{}", 409, "no operator step"),
        ("POST", "/api/clear", "{}", 409, "no fault"),
        ("GET", "/api/logs?after=x", None, 400, "'after'"),
    ]
    for method, path, body, code, words in cases:
        status, answer = call(daemon, method, path, body, token=t)
        assert status == code, (path, body, answer)
        assert words in answer["error"], (path, answer)


def test_invalid_protocol_rejected_with_validate_problems(daemon, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("protocol: bad\nsteps:\n  - pull: {velocity: 3 parsecs, intruder: wire}\n"
                   "  - tare: {duration: -1 s}\n")
    before = call(daemon, "GET", "/api/jobs")[1]
    status, body = call(daemon, "POST", "/api/jobs", json.dumps({"protocol": str(bad)}),
                        token=token(daemon))
    assert status == 422
    out = subprocess.run([sys.executable, "-m", "rig.cli", "validate", str(bad)],
                         capture_output=True, text=True)
    assert out.returncode != 0
    for problem in body["problems"]:
        assert problem.startswith(f"{bad}:")
        assert problem in out.stdout + out.stderr
    assert len(body["problems"]) >= 2
    assert call(daemon, "GET", "/api/jobs")[1] == before  # nothing entered the queue


def test_submit_and_follow_to_completion(daemon):
    job = submit(daemon, "quick")
    assert job["status"] in ("queued", "running") and job["units_total"] == 3
    done = daemon.wait_job(job["id"], ("done", "faulted", "aborted"), timeout=60)
    assert done["status"] == "done", done
    assert done["counts"]["done"] == 3
    run = Path(done["run_file"])
    assert run.exists() and run.with_name(run.stem + ".journal.jsonl").exists()
    jobs = call(daemon, "GET", "/api/jobs")[1]
    assert any(j["id"] == job["id"] for j in jobs["history"])
    logs = call(daemon, "GET", "/api/logs?limit=1000")[1]["entries"]
    mine = [e for e in logs if e["job"] == job["id"]]
    assert mine[0]["kind"] == "submit" and mine[-1]["kind"] == "end"


def test_pause_resume_then_abort(daemon):
    t = token(daemon)
    job = submit(daemon, "long")
    daemon.wait(lambda s: s["job"] and s["job"]["id"] == job["id"] and s["progress"]
                and s["progress"]["units_done"] >= 1, what="the first unit")
    status, body = call(daemon, "POST", "/api/pause", "", token=t)
    assert status == 200 and "pauses" in body["message"]
    s = daemon.wait(lambda s: s["state"] == "paused" and s, what="paused")
    assert s["queue_state"] == "held"
    done_at_pause = s["progress"]["units_done"]
    assert done_at_pause < 13
    # paused at a unit boundary: the unit count does not move while paused
    for _ in range(5):
        assert daemon.status()["progress"]["units_done"] == done_at_pause
    status, body = call(daemon, "POST", "/api/resume", "", token=t)
    assert status == 200 and "resumes" in body["message"]
    daemon.wait(lambda s: s["state"] == "running" and s["progress"]["units_done"]
                > done_at_pause, what="running again")
    status, body = call(daemon, "POST", "/api/abort", json.dumps({"reason": "test abort"}),
                        token=t)
    assert status == 200
    end = daemon.wait_job(job["id"], ("aborted", "done"), timeout=30)
    assert end["status"] == "aborted", end
    assert "test abort" in end["reason"]
    s = daemon.status()
    assert s["state"] == "idle" and s["queue_state"] == "held"
    # held: a new job waits in the queue until resume
    nxt = submit(daemon, "quick")
    assert daemon.job(nxt["id"])["status"] == "queued"
    assert daemon.status()["queued"] == 1
    status, _ = call(daemon, "POST", "/api/abort", "{}", token=t)
    assert status == 409  # nothing runs
    assert call(daemon, "POST", "/api/resume", "{}", token=t)[0] == 200
    assert daemon.wait_job(nxt["id"], ("done",))["status"] == "done"


def test_cancel_a_queued_job(daemon):
    t = token(daemon)
    assert call(daemon, "POST", "/api/pause", "{}", token=t)[0] == 200
    job = submit(daemon, "quick")
    status, body = call(daemon, "POST", f"/api/jobs/{job['id']}/cancel", "{}", token=t)
    assert status == 200 and body["status"] == "cancelled"
    status, body = call(daemon, "POST", f"/api/jobs/{job['id']}/cancel", "{}", token=t)
    assert status == 409 and "cancelled" in body["error"]
    assert call(daemon, "POST", "/api/resume", "{}", token=t)[0] == 200
    assert daemon.job(job["id"])["status"] == "cancelled"


def test_confirm_answers_the_operator_step(daemon):
    t = token(daemon)
    job = submit(daemon, "attended")
    s = daemon.wait(lambda s: s["prompt"] and s, what="the operator prompt")
    assert "glue the 2 mm bead" in s["prompt"]["message"]
    assert s["job"]["id"] == job["id"]
    # shown with the prompt: what the instruments confirmed before hands go in
    safety = s["prompt"]["safety"]
    assert "drive off (read back: outputs 1, 2 OFF)" in safety and "stage at rest" in safety
    status, body = call(daemon, "POST", "/api/confirm",
                        json.dumps({"prompt": s["prompt"]["id"] + 1}), token=t)
    assert status == 409  # not the prompt that waits
    status, body = call(daemon, "POST", "/api/confirm",
                        json.dumps({"prompt": s["prompt"]["id"]}), token=t)
    assert status == 200 and "glue" in body["message"]
    assert daemon.wait_job(job["id"], ("done", "faulted"))["status"] == "done"


def test_unix_socket_only(tmp_path, capsys):
    from rig.cli import daemon as client_cmd

    sock = tmp_path / "rig.sock"
    with DaemonProcess(tmp_path / "state", "--socket", str(sock), "--no-tcp") as d:
        assert "url" not in d.info and d.info["socket"] == str(sock)
        assert stat.S_IMODE(sock.stat().st_mode) == 0o600
        assert d.status()["state"] == "idle"
        assert "listening on " + str(sock) in d.log_text()
        (tmp_path / "quick.yaml").write_text(QUICK)
        job = d.client.post("/api/jobs", {"protocol": str(tmp_path / "quick.yaml")})
        assert d.wait_job(job["id"], ("done", "faulted"))["status"] == "done"
        d.client.token = "wrong"
        with pytest.raises(Exception, match="wrong token"):
            d.client.post("/api/pause")
        ns = client_cmd.argparse.Namespace(command="status", state_dir=d.state_dir, json=False)
        assert client_cmd.run(ns) == 0
        assert f"daemon unix:{sock}" in capsys.readouterr().out
    assert not sock.exists()


# ---- status that is true (issue: paused shown as "running", ETA counting down) --------
def client_out(d: DaemonProcess, capsys, verb: str) -> str:
    from rig.cli import daemon as client_cmd

    ns = client_cmd.argparse.Namespace(command=verb, state_dir=d.state_dir, json=False, n=10)
    assert client_cmd.run(ns) == 0
    return capsys.readouterr().out


def test_a_paused_job_is_shown_paused_with_its_eta_frozen(daemon, capsys):
    t = token(daemon)
    job = submit(daemon, "long")
    daemon.wait(lambda s: s["job"] and s["job"]["id"] == job["id"] and s["progress"]
                and s["progress"]["units_done"] >= 1, what="the first unit")
    assert call(daemon, "POST", "/api/pause", "", token=t)[0] == 200
    s = daemon.wait(lambda s: s["state"] == "paused" and s, what="paused")
    assert (s["activity"], s["eta_frozen"]) == ("paused", True)
    out = client_out(daemon, capsys, "status")
    assert "state paused" in out and f"({'paused'})" in out and "(frozen: paused)" in out
    assert "(running)" not in out
    rows = client_out(daemon, capsys, "queue")
    assert f"{job['id']:>4} paused" in rows, rows
    assert call(daemon, "POST", "/api/abort", "{}", token=t)[0] == 200
    daemon.wait_job(job["id"], ("aborted",), timeout=30)
    assert call(daemon, "POST", "/api/resume", "{}", token=t)[0] == 200
    s = daemon.status()
    assert (s["activity"], s["eta_frozen"]) == ("idle", True)


def test_waiting_for_the_operator_is_shown_as_such(daemon, capsys):
    t = token(daemon)
    job = submit(daemon, "attended")
    s = daemon.wait(lambda s: s["prompt"] and s, what="the operator prompt")
    assert (s["activity"], s["eta_frozen"]) == ("waiting_for_operator", True)
    assert s["activity_label"] == "waiting for the operator"
    out = client_out(daemon, capsys, "status")
    assert "state waiting for the operator" in out and "(waiting_for_operator)" in out
    assert call(daemon, "POST", "/api/confirm", json.dumps({"prompt": s["prompt"]["id"]}),
                token=t)[0] == 200
    assert daemon.wait_job(job["id"], ("done", "faulted"))["status"] == "done"


def test_each_activity_has_a_label_and_unsafe_comes_first():
    from rig.daemon.activity import LABELS, activity, eta_frozen

    assert activity("running", prompt=False, unsafe=False) == "running"
    assert activity("running", prompt=True, unsafe=False) == "waiting_for_operator"
    assert activity("suspended", prompt=True, unsafe=True) == "safe_state_not_confirmed"
    assert activity("suspended", prompt=False, unsafe=False) == "suspended"
    assert all(activity(s, prompt=False, unsafe=False) in LABELS for s in
               ("idle", "running", "paused", "suspended", "aborting", "faulted", "done"))
    assert not eta_frozen("running") and eta_frozen("suspended")


def test_a_client_on_the_wrong_state_dir_is_told_where_the_daemon_is(daemon, tmp_path):
    from rig.daemon.client import daemon_answering_elsewhere

    port = daemon.info["port"]
    assert daemon_answering_elsewhere(tmp_path, port) == str(daemon.state_dir)
    assert daemon_answering_elsewhere(daemon.state_dir, port) is None  # the same one
    with socket.socket() as free:  # nothing listens there
        free.bind(("127.0.0.1", 0))
        assert daemon_answering_elsewhere(tmp_path, free.getsockname()[1]) is None
