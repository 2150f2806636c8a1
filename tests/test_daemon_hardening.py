"""The daemon against what a day in the lab (and a hostile web page) sends it: a protocol
whose parse runs away, 50 submits at once, idle and half-sent connections, huge bodies,
foreign Host headers, a state dir left readable by others."""

from __future__ import annotations

import http.client
import json
import os
import socket
import stat
import threading
import time
from pathlib import Path

import pytest

from rig.daemon.testing import DaemonProcess

QUICK = """\
protocol: quick
seed: 3
steps:
  - home: {}
  - pull: {intruder: wire, velocity: 2 mm/s, distance: 2 mm, return: true, settle: 1 s,
           vibration: 50 %, record: {force: auto, lid: auto}}
"""

# Half a minute of wall time or more on the simulated rig: still running when a
# validation that runs to its time limit (3 s here) is refused. The test aborts it.
LONG = "protocol: long\nseed: 5\nsteps:\n  - home: {}\n  - sweep:\n      over: {velocity: [" + \
    ", ".join(f"{20 + 5 * i} um/s" for i in range(40)) + """]}
      repeats: 5
      each:
        - pull: {intruder: wire, distance: 1.5 mm, return: true, settle: 1 s,
                 vibration: 50 %, record: {force: raw, lid: auto}}
"""

# Main's parser evaluates unit expressions: this one spins for minutes inside one C call
# (holding the GIL, so in the daemon's process nothing else ran, SIGTERM included). Once
# the parser refuses it by itself, the test still checks that nothing stalls.
RUNAWAY = """\
protocol: runaway
steps:
  - sweep:
      over: {velocity: [9**9**9 um/s]}
      each:
        - pull: {intruder: wire, distance: 2 mm, return: true, vibration: 50 %}
"""


def big_sweep(points: int) -> str:
    """A valid protocol of ``points`` pulls: ordinary, only large."""
    velocities = ", ".join(f"{20 + 0.001 * i:.3f} um/s" for i in range(points))
    return ("protocol: big\nsteps:\n  - sweep:\n      over: {velocity: [" + velocities +
            "]}\n      each:\n        - pull: {intruder: wire, distance: 0.1 mm, "
            "return: true, vibration: 50 %}\n")


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    root = tmp_path_factory.mktemp("hardening")
    for name, text in (("quick", QUICK), ("long", LONG), ("runaway", RUNAWAY)):
        (root / f"{name}.yaml").write_text(text)
    d = DaemonProcess(root / "state", "--request-timeout", "1", "--validate-timeout", "3",
                      "--socket", str(root / "rig.sock"))
    d.start()
    d.protocols = root  # type: ignore[attr-defined]
    yield d
    assert d.stop(timeout=30) == 0, d.log_text()[-3000:]


def token(d: DaemonProcess) -> str:
    return (d.state_dir / "token").read_text().strip()


def request(d: DaemonProcess, method: str, path: str, body: dict | None = None, *,
            headers: dict[str, str] | None = None, timeout: float = 20.0,
            auth: bool = False) -> tuple[int, dict]:
    conn = http.client.HTTPConnection("127.0.0.1", d.info["port"], timeout=timeout)
    h = dict(headers or {})
    if auth:
        h["Authorization"] = f"Bearer {token(d)}"
    try:
        conn.request(method, path, body=None if body is None else json.dumps(body),
                     headers=h)
        r = conn.getresponse()
        stream = r.getheader("Content-Type") == "text/event-stream"
        raw = b"" if stream else r.read()  # a stream does not end
    finally:
        conn.close()
    return r.status, (json.loads(raw) if raw.startswith(b"{") else {"raw": raw})


def raw_exchange(address: tuple[str, int] | str, data: bytes, *, timeout: float = 20.0
                 ) -> tuple[bytes, bool]:
    """Send ``data`` and read until the daemon closes the connection: (what it sent,
    whether it closed within ``timeout``)."""
    family = socket.AF_UNIX if isinstance(address, str) else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        s.connect(address)
        if data:
            s.sendall(data)
        got = b""
        try:
            while chunk := s.recv(65536):
                got += chunk
        except TimeoutError:
            return got, False
        except ConnectionResetError:
            pass
        return got, True


def status_code(answer: bytes) -> int:
    return int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/") else 0


# ---- a runaway validation ------------------------------------------------------------
def test_a_runaway_parse_neither_stalls_the_run_nor_the_api(daemon):
    job = daemon.client.post("/api/jobs", {"protocol": str(daemon.protocols / "long.yaml")})
    daemon.wait(lambda s: s["progress"] and s["progress"]["units_done"] >= 1,
                what="the long job's first unit")
    answer: dict = {}

    def submit() -> None:
        t0 = time.monotonic()
        answer["status"], answer["body"] = request(
            daemon, "POST", "/api/jobs", {"protocol": str(daemon.protocols / "runaway.yaml")},
            auth=True, timeout=60)
        answer["s"] = time.monotonic() - t0

    t = threading.Thread(target=submit)
    rig_t0 = daemon.status()["progress"]["rig_time_s"]
    t.start()
    slowest, rig_t1 = 0.0, rig_t0
    while t.is_alive():  # bounded by the submit's own 60 s time-out
        t0 = time.monotonic()
        status, s = request(daemon, "GET", "/api/status", timeout=10)
        slowest = max(slowest, time.monotonic() - t0)
        assert status == 200
        if s["progress"]:
            rig_t1 = s["progress"]["rig_time_s"]
        t.join(0.05)
    assert answer["status"] == 422, answer
    problems = answer["body"]["problems"]
    assert problems and all(p.startswith(str(daemon.protocols / "runaway.yaml")) for p in
                            problems), problems
    assert slowest < 2.0, f"status took {slowest:.2f} s while the protocol was validated"
    if answer["s"] > 1.0:  # the parser spun: the run went on meanwhile
        assert rig_t1 > rig_t0, (rig_t0, rig_t1)
    assert daemon.job(job["id"])["status"] == "running"
    # validation goes on (a killed validator is replaced): the next protocol is queued
    nxt = daemon.client.post("/api/jobs", {"protocol": str(daemon.protocols / "quick.yaml")})
    assert nxt["units_total"] == 2
    daemon.client.post("/api/abort", {"reason": "test over"})
    assert daemon.wait_job(job["id"], ("aborted",))["status"] == "aborted"
    daemon.client.post(f"/api/jobs/{nxt['id']}/cancel")
    daemon.client.post("/api/resume")


def validator_children() -> set[int]:
    """Pids of this process's protocol validator children (from /proc)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            cmd = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == os.getpid() and b"rig.daemon.validation" in cmd:
            found.add(int(entry.name))
    return found


def test_validation_past_its_time_limit_is_refused_and_its_process_killed(tmp_path):
    from rig.daemon.validation import Validator
    from rig.protocol import ProtocolError
    from rig.protocol.rigload import SIM_RIG

    big = tmp_path / "big.yaml"
    big.write_text(big_sweep(3000))  # valid; no parse of 3000 pulls takes 1 ms
    v = Validator(SIM_RIG, time_limit_s=0.001, children=1)
    try:
        v.warm()
        end = time.monotonic() + 60
        while not (started := validator_children()) and time.monotonic() < end:
            time.sleep(0.01)  # bounded poll of a child process
        assert len(started) == 1
        with pytest.raises(ProtocolError) as err:
            v.validate(big)  # on the child just started (the only one allowed)
        assert err.value.problems[0].startswith(f"{big}: refused: validating it took more "
                                                "than 0.001 s (rig daemon --validate-timeout)")
        assert not (started & validator_children())  # killed and reaped
    finally:
        v.close()


def test_validation_past_its_memory_limit_is_refused(tmp_path):
    from rig.daemon.validation import Validator
    from rig.protocol import ProtocolError
    from rig.protocol.rigload import SIM_RIG

    big = tmp_path / "big.yaml"
    big.write_text(big_sweep(3000))  # valid; its 3000 units need more than 1 MiB
    v = Validator(SIM_RIG, memory_mib=1, time_limit_s=120, children=1)
    try:
        with pytest.raises(ProtocolError) as err:
            v.validate(big)
        assert err.value.problems == [
            f"{big}: refused: validating it needed more than 1 MiB (rig daemon "
            "--validate-memory); look for a sweep, repeat count or frequency list that "
            "expands to a huge plan"]
    finally:
        v.close()


# ---- many clients, misbehaving clients -------------------------------------------------
def test_fifty_simultaneous_submits_are_all_answered(tmp_path):
    (tmp_path / "quick.yaml").write_text(QUICK)
    with DaemonProcess(tmp_path / "state") as d:
        d.client.post("/api/pause")  # queued, not run
        d.client.post("/api/jobs", {"protocol": str(tmp_path / "quick.yaml")})  # warm
        go = threading.Barrier(50)
        answers: list[object] = []

        def submit() -> None:
            go.wait()
            try:
                answers.append(request(d, "POST", "/api/jobs",
                                       {"protocol": str(tmp_path / "quick.yaml")},
                                       auth=True, timeout=30)[0])
            except OSError as exc:  # a reset from a full listen backlog
                answers.append(repr(exc))

        threads = [threading.Thread(target=submit) for _ in range(50)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert answers == [201] * 50, answers
        assert d.status()["queued"] == 51


def test_idle_half_sent_and_huge_requests_are_cut_off_while_status_answers(daemon):
    port = daemon.info["port"]
    address = ("127.0.0.1", port)
    post = (f"POST /api/jobs HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: Bearer "
            f"{token(daemon)}\r\nContent-Type: application/json\r\n")
    results: dict[str, list[tuple[bytes, bool]]] = {"idle": [], "half": [], "huge": [],
                                                    "headers": []}
    cases = {
        "idle": b"",  # connects and says nothing
        "half": (post + "Content-Length: 1000\r\n\r\n").encode() + b'{"protocol": "/x',
        "huge": (post + f"Content-Length: {10 ** 12}\r\n\r\n").encode(),
        "headers": f"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nX-A: ".encode(),
    }

    def misbehave(kind: str) -> None:
        results[kind].append(raw_exchange(address, cases[kind], timeout=20))

    threads = [threading.Thread(target=misbehave, args=(kind,))
               for kind in cases for _ in range(15)]
    for t in threads:
        t.start()
    slowest = 0.0
    for _ in range(20):
        t0 = time.monotonic()
        assert request(daemon, "GET", "/api/status", timeout=10)[0] == 200
        slowest = max(slowest, time.monotonic() - t0)
    for t in threads:
        t.join(60)
    assert slowest < 2.0, f"status took {slowest:.2f} s among misbehaving clients"
    for kind, outcomes in results.items():
        assert len(outcomes) == 15 and all(closed for _, closed in outcomes), (kind, outcomes)
    assert all(got == b"" for got, _ in results["idle"])
    assert {status_code(got) for got, _ in results["half"]} == {408}
    assert {status_code(got) for got, _ in results["headers"]} == {408}
    for got, _ in results["huge"]:
        assert status_code(got) == 413 and b"Connection: close" in got, got
        assert b"at most 1048576 bytes" in got


def test_a_request_trickled_in_is_cut_off_at_its_deadline(daemon):
    """One byte at a time, each well within any per-read time-out: only a deadline for
    the whole request stops it."""
    port = daemon.info["port"]
    text = ("X-Pad: " + "a" * 400).encode()
    with socket.create_connection(("127.0.0.1", port), timeout=20) as s:
        t0 = time.monotonic()
        s.sendall(f"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n".encode())
        got, sent = b"", 0
        while time.monotonic() - t0 < 20 and sent < len(text):  # bounded poll of the daemon
            s.sendall(text[sent:sent + 1])
            sent += 1
            s.settimeout(0.2)
            try:
                got = s.recv(65536)
            except TimeoutError:
                continue
            break
        assert status_code(got) == 408, (got, sent)
        assert time.monotonic() - t0 < 10


def test_an_answer_before_the_body_is_read_closes_the_connection(daemon):
    """A body left unread would be parsed as the next request."""
    port = daemon.info["port"]
    smuggled = f"GET /api/logs HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n"
    body = smuggled.encode()
    data = (f"POST /api/pause HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode() + body  # no token: 401
    got, closed = raw_exchange(("127.0.0.1", port), data)
    assert closed and status_code(got) == 401
    assert got.count(b"HTTP/1.1 ") == 1, got  # the body was not answered as a request


def test_a_refused_request_still_sending_its_body_gets_the_answer(daemon):
    """A wrong token seen from the headers: the daemon takes the (small, announced) body
    before it answers and closes, so a client still sending it reads the 403 instead of
    a broken pipe (as `rig pause` with a stale token over the Unix socket did)."""
    import select

    body = json.dumps({"reason": "x" * 2000}).encode()
    head = (f"POST /api/pause HTTP/1.1\r\nHost: localhost\r\nAuthorization: Bearer wrong"
            f"\r\nContent-Length: {len(body)}\r\n\r\n").encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(20)
        s.connect(daemon.info["socket"])
        s.sendall(head)
        # The daemon must wait for the body: no answer while it is still on its way.
        readable, _, _ = select.select([s], [], [], 0.5)
        assert not readable, s.recv(4096)
        s.sendall(body)
        got = b""
        while chunk := s.recv(65536):
            got += chunk
    assert status_code(got) == 403 and b"wrong token" in got, got


# ---- the Host header (DNS rebinding) ---------------------------------------------------
@pytest.mark.parametrize("path", ["/api/status", "/api/logs", "/api/jobs", "/",
                                  "/api/stream", "/openapi.json"])
def test_a_foreign_host_is_refused_with_421(daemon, path):
    status, body = request(daemon, "GET", path, headers={"Host": f"evil.example:"
                                                                 f"{daemon.info['port']}"})
    assert status == 421, body
    assert "evil.example" in body["error"]
    assert f"http://127.0.0.1:{daemon.info['port']}/" in body["error"]


def test_control_with_a_foreign_host_is_refused_even_with_the_token(daemon):
    status, body = request(daemon, "POST", "/api/pause", {}, auth=True,
                           headers={"Host": "rebound.attacker.example"})
    assert status == 421, body
    assert daemon.status()["queue_state"] != "held"


@pytest.mark.parametrize("host", ["127.0.0.1:{port}", "localhost:{port}", "localhost",
                                  "127.0.0.1", "[::1]:{port}", "[::1]", "LOCALHOST:{port}",
                                  "localhost:9000"])
def test_loopback_names_are_accepted(daemon, host):
    status, body = request(daemon, "GET", "/api/status",
                           headers={"Host": host.format(port=daemon.info["port"])})
    assert status == 200, body


@pytest.mark.parametrize("headers", ["", "Host: 127.0.0.1\r\nHost: evil.example\r\n",
                                     "Host: localhost.evil.example\r\n",
                                     "Host: 127.0.0.1.evil.example\r\n",
                                     "Host: localhost:80:80\r\n"])
def test_a_missing_doubled_or_lookalike_host_over_tcp_is_refused(daemon, headers):
    data = f"GET /api/status HTTP/1.1\r\n{headers}Connection: close\r\n\r\n".encode()
    got, _ = raw_exchange(("127.0.0.1", daemon.info["port"]), data)
    assert status_code(got) == 421, got


@pytest.mark.parametrize(("headers", "code"), [("Host: localhost\r\n", 200), ("", 200),
                                               ("Host: evil.example\r\n", 421)])
def test_the_unix_socket_takes_what_curl_sends(daemon, headers, code):
    data = f"GET /api/status HTTP/1.1\r\n{headers}Connection: close\r\n\r\n".encode()
    got, closed = raw_exchange(daemon.info["socket"], data)
    assert closed and status_code(got) == code, got


# ---- the state dir -------------------------------------------------------------------
def test_a_loose_state_dir_and_its_files_are_tightened_with_a_warning(tmp_path):
    import sqlite3

    state = tmp_path / "state"
    state.mkdir(mode=0o755)
    state.chmod(0o755)
    (state / "token").write_text("a-token-made-by-hand-0123456789abcdefghijkl\n")
    sqlite3.connect(state / "daemon.sqlite").close()
    (state / "daemon.lock").write_text("")
    for name in ("token", "daemon.sqlite", "daemon.lock"):
        (state / name).chmod(0o644)
    old = os.umask(0o022)  # the daemon's new files must not depend on its umask
    try:
        d = DaemonProcess(state).start()
    finally:
        os.umask(old)
    try:
        assert stat.S_IMODE(state.stat().st_mode) == 0o700
        files = ["token", "daemon.sqlite", "daemon.sqlite-wal", "daemon.sqlite-shm",
                 "daemon.json", "daemon.lock"]
        modes = {n: oct(stat.S_IMODE((state / n).stat().st_mode)) for n in files}
        assert modes == dict.fromkeys(files, oct(0o600))
        warnings = [ln for ln in d.log_text().splitlines() if "WARNING" in ln]
        for what in (f"{state} was mode 0755", f"{state / 'token'} was mode 0644",
                     f"{state / 'daemon.sqlite'} was mode 0644",
                     f"{state / 'daemon.lock'} was mode 0644"):
            assert any(what in ln for ln in warnings), (what, warnings)
    finally:
        d.stop()


# ---- the API description -------------------------------------------------------------
def test_openapi_describes_the_new_answers():
    from rig.daemon import openapi

    spec = openapi.spec()
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            assert "421" in op["responses"], (method, path)
            if method == "post":
                assert {"408", "411", "413"} <= set(op["responses"]), path
    assert "503" in spec["paths"]["/api/jobs"]["post"]["responses"]
