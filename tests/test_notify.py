"""Notifications for unattended runs (`rig.notify`), delivered through Apprise to an HTTP
endpoint this test starts on loopback (``json://127.0.0.1:PORT/...``): a fault, a long
suspension and its end, an instrument not confirmed safe, the operator asked, the end of
a run, from the engine on the simulated rig, from `rig run --notify` and from the
daemon; a dead endpoint, a full queue and the rate limit never hold the run back."""

from __future__ import annotations

import json
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import pytest
from enginekit import SIM_RIG, protocol, run

from rig.config import load_rig_config
from rig.errors import ConfigError
from rig.notify import Channel, Message, Notifier, NotifyConfig, mask, resolve_urls

ROOT = Path(__file__).resolve().parents[1]
WAIT_S = 60.0  # bound of every wait on a thread or a child process


class Sink:
    """An HTTP endpoint on loopback that keeps every JSON body Apprise posts to it."""

    def __init__(self) -> None:
        self.messages: list[dict[str, Any]] = []
        self.paths: list[str] = []
        self.cond = threading.Condition()
        sink = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
                with sink.cond:
                    sink.messages.append(json.loads(body))
                    sink.paths.append(self.path)
                    sink.cond.notify_all()
                self.send_response(200)
                self.send_header("Content-Length", "0")
                self.end_headers()

            def log_message(self, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        self.thread = threading.Thread(target=self.server.serve_forever,
                                       kwargs={"poll_interval": 0.05}, daemon=True)
        self.thread.start()

    def url(self, path: str = "hook") -> str:
        return f"json://127.0.0.1:{self.port}/{path}"

    def titles(self) -> list[str]:
        with self.cond:
            return [m["title"] for m in self.messages]

    def wait_for(self, text: str, timeout: float = WAIT_S) -> dict[str, Any]:
        """The first message whose title holds ``text`` (bounded wait)."""
        end = time.monotonic() + timeout
        with self.cond:
            while True:
                for m in self.messages:
                    if text in m["title"]:
                        return m
                left = end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no message {text!r} in {timeout} s; got "
                                         f"{[m['title'] for m in self.messages]}")
                self.cond.wait(left)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def sink():
    s = Sink()
    yield s
    s.close()


def dead_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again: nothing listens there


def notifier(*urls: str, **kw: Any) -> Notifier:
    cfg = NotifyConfig(tuple(urls), **{k: v for k, v in kw.items()
                                       if k in NotifyConfig.__dataclass_fields__})
    rest = {k: v for k, v in kw.items() if k not in NotifyConfig.__dataclass_fields__}
    return Notifier(cfg, where="the test", **rest)


def run_with(n: Notifier, path: Path, inject: Any = None, name: str = "fast") -> Any:
    """`enginekit.run` with the notifier as a listener, told the end as `rig run` does."""
    n.start_run(name, path.parent / "runs" / "x.h5")

    def on_event(sim, engine, kind, message, data):
        if engine is not None and n._engine is None:
            n.attach(engine)
        n(kind, message, data)
        if inject is not None:
            inject(sim, engine, kind, message, data)

    res = run(path, on_event=on_event)
    o = res.outcome
    n.finish(o.status, o.reason, unsafe=[c.line() for c in o.unsafe],
             safety=[c.line() for c in o.safety], counts=o.counts)
    return res


# ---- the rig config's notify: section ----------------------------------------------
def rig_yaml(tmp_path: Path, notify: str) -> Path:
    p = tmp_path / "rig.yaml"
    p.write_text(f"rig: t\nnotify:\n{notify}", encoding="utf-8")
    return p


def test_the_notify_section_is_read_with_units_and_defaults(tmp_path):
    cfg = load_rig_config(rig_yaml(tmp_path, "  urls: [json://127.0.0.1:9/x, env:LAB_NTFY, "
                                   "file:secrets/notify.urls]\n"
                                   "  suspend_after: 15 min\n"
                                   "  rate: {messages: 3, per: 1 h}\n"
                                   "  timeout: 5 s\n  events: [fault, end]\n")).notify
    assert cfg.urls == ("json://127.0.0.1:9/x", "env:LAB_NTFY",
                        f"file:{tmp_path / 'secrets/notify.urls'}")
    assert (cfg.suspend_after_s, cfg.rate_messages, cfg.rate_per_s, cfg.timeout_s) == (
        900.0, 3, 3600.0, 5.0)
    assert cfg.on == {"fault", "end"}
    assert cfg.origins[1] == f"{tmp_path / 'rig.yaml'}:3 notify.urls[1]"
    assert load_rig_config(rig_yaml(tmp_path, "  urls: []\n")).notify.suspend_after_s == 600


@pytest.mark.parametrize(("text", "line", "says"), [
    ("  suspend_after: 10\n", 3, "notify.suspend_after: a duration needs its unit: write "
                                 "'10 min' or '10 s'"),
    ("  urls: [nonsense://x]\n", 3, "notify.urls[0]: Apprise does not understand this URL"),
    ("  urls: [just-text]\n", 3, "not an Apprise URL"),
    ("  colour: red\n", 3, "notify.colour: unknown key; known: urls, suspend_after"),
    ("  rate: {messages: 0, per: 1 min}\n", 3, "notify.rate.messages: must be a whole number"),
    ("  urls: []\n  events: [faults]\n", 4, "notify.events: must be a list of fault, "
                                             "suspended"),
    ("  timeout: -1 s\n", 3, "notify.timeout: must be > 0"),
])
def test_a_bad_notify_section_is_an_error_at_its_line(tmp_path, text, line, says):
    path = rig_yaml(tmp_path, text)
    with pytest.raises(ConfigError) as err:
        load_rig_config(path)
    assert f"{path}:{line} " in str(err.value) and says in str(err.value), str(err.value)


def test_secrets_are_read_late_and_never_logged_whole(tmp_path, monkeypatch):
    secret = "tk_4f9a8e7d6c5b"
    urls = tmp_path / "notify.urls"
    urls.write_text(f"# the lab's\njson://bot:{secret}@127.0.0.1:9/a\n", encoding="utf-8")
    monkeypatch.setenv("LAB_HOOK", f"ntfy://{secret}")
    got, problems = resolve_urls(NotifyConfig(("env:LAB_HOOK", f"file:{urls}", "env:UNSET_X"),
                                              origins=("rig.yaml:3", "rig.yaml:4", "cli")))
    assert got == [f"ntfy://{secret}", f"json://bot:{secret}@127.0.0.1:9/a"]
    assert problems == ["cli: the environment variable UNSET_X is not set: no notification "
                        "through it"]
    for url in [*got, f"slack://{secret}/B1/C1", f"mailtos://lab:{secret}@mail.example.org",
                f"json://127.0.0.1:8080/hook?token={secret}"]:
        assert secret not in mask(url), mask(url)
    assert mask("json://127.0.0.1:8080/hook?token=x").startswith("json://127.0.0.1:8080/...")
    assert mask(f"slack://{secret}/B1/C1").startswith("slack://***/...")


# ---- from the engine, on the simulated rig -------------------------------------------
def test_a_skipped_unit_and_the_end_reach_the_endpoint(tmp_path, sink):
    n = notifier(sink.url())
    state = {"done": False}

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and not state["done"]:
            state["done"] = True
            sim.overload_force(3.5)  # beyond the tension limit: an overload
        elif kind == "fault":
            sim.clear_overload()

    path = protocol(tmp_path, policy="overload: skip_unit, default: abort")
    res = run_with(n, path, inject)
    assert res.outcome.status == "done", res.outcome.reason
    n.close()
    skipped = sink.wait_for("unit skipped")
    body = skipped["message"]
    assert skipped["type"] == "warning"
    assert "overload" in body and "policy: skip_unit" in body
    assert "unit u0002-" in body and "run file " in body and "[fast]" in skipped["title"]
    end = sink.wait_for("run done")
    assert end["type"] == "success"
    assert "Safe state confirmed: generator" in end["message"]
    assert "rig report" in end["message"]
    assert sink.titles() == [skipped["title"], end["title"]]
    assert n.counts == {"sent": 2, "failed": 0, "dropped": 0, "held": 0}
    assert sink.paths == ["/hook", "/hook"]


LINK = """
protocol: link
rig: {rig}
steps:
  - prepare: {{vibration: 100 %, duration: 10 s}}
  - pull: {{vibration: 50 %, velocity: 2 mm/s, distance: 2 mm, return: true}}
on_fault: {{link_lost: suspend, default: abort}}
"""


def test_a_long_suspension_is_told_and_its_end_too(tmp_path, sink):
    # The suspension lasts until its message has arrived: then the link comes back.
    n = notifier(sink.url(), suspend_after_s=0.2)

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull attempt 1" in message:
            sim.drop_generator_link()
        elif kind == "suspended":
            def mend() -> None:
                sink.wait_for("suspended for")
                sim.restore_generator_link()
            threading.Thread(target=mend, daemon=True).start()

    res = run_with(n, protocol(tmp_path, LINK.format(rig=SIM_RIG)), inject, name="link")
    assert res.outcome.status == "done", res.outcome.reason
    n.close()
    told = sink.wait_for("suspended for")
    assert "suspended on link_lost" in told["message"]
    assert "going on by itself once it clears" in told["message"]
    assert "Ctrl-C" in told["message"]  # rig run's hint (the daemon's: rig abort)
    # the lost link doubted the instruments: the generator could not confirm it was safe
    unsafe = sink.wait_for("generator NOT confirmed safe")
    assert unsafe["type"] == "failure" and "before anyone touches the cell" in unsafe["message"]
    assert "recovered after" not in told["title"]
    back = sink.wait_for("recovered, the run goes on")
    assert "link_lost cleared after" in back["message"]
    sink.wait_for("run done")


def test_a_short_suspension_is_not_told(tmp_path, sink):
    n = notifier(sink.url(), suspend_after_s=3600.0, on=frozenset({"suspended", "end"}))

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull attempt 1" in message:
            sim.drop_generator_link()
        elif kind == "suspended":
            sim.restore_generator_link()

    res = run_with(n, protocol(tmp_path, LINK.format(rig=SIM_RIG)), inject, name="link")
    assert res.outcome.status == "done", res.outcome.reason
    assert "suspended" in res.kinds() and "recovered" in res.kinds()
    n.close()
    assert sink.titles() == ["sonorig: run done [link]"]


def test_a_run_stopped_with_an_instrument_not_safe_says_so(tmp_path, sink):
    n = notifier(sink.url(), suspend_after_s=3600.0)

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message:
            sim.drop_generator_link()  # left down: nobody can switch the outputs off
        elif kind == "suspended":
            engine.request_abort("SIGTERM received")

    res = run_with(n, protocol(tmp_path, LINK.format(rig=SIM_RIG)), inject, name="link")
    assert res.outcome.status == "interrupted"
    n.close()
    end = sink.wait_for("rig NOT confirmed safe")
    assert end["type"] == "failure"
    body = end["message"]
    assert "the run ended interrupted: SIGTERM received" in body
    assert "NOT confirmed safe: generator" in body and "last reported: outputs ON" in body
    assert "check the instruments named above before anyone touches the cell" in body
    assert "rig resume " in body


def test_a_fault_that_stops_the_run_is_one_message_that_says_what_to_do(tmp_path, sink):
    n = notifier(sink.url())

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message:
            sim.stall_stage()

    res = run_with(n, protocol(tmp_path, policy="default: abort"), inject)
    assert res.outcome.status == "faulted"
    n.close()
    end = sink.wait_for("run faulted: stage_fault")
    assert end["type"] == "failure"
    assert "Safe state confirmed: " in end["message"]
    assert "fix the cause, then `rig resume " in end["message"]
    assert sink.titles() == [end["title"]]  # no second message for the same fault


# ---- never in the run's way ----------------------------------------------------------
def test_a_dead_endpoint_fails_quietly_and_the_run_goes_on(tmp_path, caplog):
    port = dead_port()
    url = f"json://bot:tk_secret77@127.0.0.1:{port}/hook"
    n = notifier(url, timeout_s=1.0)

    def inject(sim, engine, kind, message, data):
        if kind == "unit_start" and "pull" in message and not inject.done:
            inject.done = True
            sim.overload_force(3.5)
        elif kind == "fault":
            sim.clear_overload()
    inject.done = False

    with caplog.at_level(logging.WARNING, logger="rig.notify"):
        res = run_with(n, protocol(tmp_path, policy="overload: skip_unit, default: abort"),
                       inject)
        assert res.outcome.status == "done", res.outcome.reason
        n.close()
    assert n.counts["sent"] == 0 and n.counts["failed"] == 2
    warnings = [r.getMessage() for r in caplog.records if r.name == "rig.notify"]
    assert any(f"notify json://127.0.0.1:{port}/... [" in w and "not delivered" in w
               for w in warnings), warnings
    assert not any("tk_secret77" in w for w in warnings)


def test_a_full_queue_drops_and_counts_without_waiting():
    release, entered = threading.Event(), threading.Event()
    sent: list[str] = []

    def stuck(title: str, body: str, severity: str) -> bool:
        entered.set()
        release.wait(WAIT_S)  # an endpoint that never answers (until the test lets it)
        sent.append(title)
        return True

    ch = Channel("stuck://", stuck, rate_messages=100, rate_per_s=60.0, queue_size=3)
    assert ch.offer(Message("fault", "m0", ""))
    assert entered.wait(WAIT_S)  # m0 is in the sender's hands, which do not come back
    offered: list[bool] = []
    done = threading.Event()

    def offer_all() -> None:  # the engine's side
        for i in range(1, 10):
            offered.append(ch.offer(Message("fault", f"m{i}", "")))
        done.set()

    threading.Thread(target=offer_all, daemon=True).start()
    assert done.wait(WAIT_S), "offer() waited on the endpoint"
    assert offered == [True] * 3 + [False] * 6  # 3 queued, the rest dropped and counted
    assert ch.counts["dropped"] == 6
    release.set()
    assert ch.close(WAIT_S)
    assert sent == ["m0", "m1", "m2", "m3"] and ch.counts["sent"] == 4


def test_the_rate_limit_holds_and_sends_what_it_held_as_one_summary(sink):
    n = notifier(sink.url(), rate_messages=2, rate_per_s=3600.0)
    n.start_run("paper-wire", "runs/pw.h5", job=7)
    for i in range(5):
        n("operator", f"asked the operator: step {i} (drive off)", {"unit_id": f"u{i}"})
    sink.wait_for("waiting for the operator")
    n.close()
    titles = sink.titles()
    assert len(titles) == 3, titles  # 2 in the window, then one summary at the close
    assert titles[2] == "sonorig: waiting for the operator [paper-wire] (+2 more)"
    summary = sink.messages[2]["message"]
    assert "3 message(s) held back by the rate limit (2 per 60 min)" in summary
    assert "step 4" in summary  # the latest held message in full
    assert n.counts == {"sent": 3, "failed": 0, "dropped": 0, "held": 3}
    assert "job 7" in sink.messages[0]["message"]
    assert "press Enter" in sink.messages[0]["message"]


def test_a_burst_over_the_rate_limit_is_held_not_dropped(sink):
    n = notifier(sink.url(), rate_messages=2, rate_per_s=3600.0)
    n.start_run("burst")
    for i in range(50):  # faster than any endpoint: the limit holds them, the queue not
        n("operator", f"asked the operator: step {i}", {"unit_id": f"u{i}"})
    n.close()
    assert n.counts == {"sent": 3, "failed": 0, "dropped": 0, "held": 48}
    summary = sink.messages[-1]["message"]
    assert "48 message(s) held back" in summary and "... and 28 more" in summary
    assert "step 49" in summary


def test_a_notifier_that_fails_inside_never_raises_into_the_run(sink):
    n = notifier(sink.url())
    n._labels = None  # type: ignore[assignment]  # broken: every unit_start fails
    n("unit_start", "u1 attempt 1: pull", {"unit_id": "u1"})
    assert n.errors == 1
    n.close()


# ---- rig run --notify and the daemon --------------------------------------------------
def test_rig_run_notify_sends_the_end_from_the_command_line(tmp_path, sink):
    proto = protocol(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT), LAB_HOOK=sink.url("from-env"))
    proc = subprocess.run(
        [sys.executable, "-m", "rig.cli", "run", str(proto), "--sim", "--out",
         str(tmp_path / "runs"), "--notify", "env:LAB_HOOK", "--notify", "env:NOT_SET_HERE"],
        capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"notify: json://127.0.0.1:{sink.port}/... [" in proc.stdout
    assert "the environment variable NOT_SET_HERE is not set" in proc.stderr
    end = sink.wait_for("run done")
    run_file = next((tmp_path / "runs").glob("fast-*.h5"))
    assert f"run file {run_file}" in end["message"]
    assert "sent by rig run on " in end["message"]
    assert sink.paths == ["/from-env"]


ATTENDED = """\
protocol: attended
attended: true
steps:
  - operator: {message: "close the lid"}
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 2 mm, vibration: 0 %}
"""


def test_the_daemon_tells_who_waits_for_the_operator_and_how_the_job_ended(tmp_path, sink):
    from rig.daemon.testing import DaemonProcess

    proto = tmp_path / "attended.yaml"
    proto.write_text(ATTENDED, encoding="utf-8")
    with DaemonProcess(tmp_path / "state", "--notify", sink.url("daemon")) as d:
        job = d.client.post("/api/jobs", {"protocol": str(proto)})
        asked = sink.wait_for("waiting for the operator")
        body = asked["message"]
        assert "close the lid" in body and "drive off" in body and "stage at rest" in body
        assert f"job {job['id']}" in body and "`rig confirm`" in body
        assert "sent by daemon on " in body
        d.client.post("/api/confirm", {})
        assert d.wait_job(job["id"], ("done", "faulted"))["status"] == "done"
        end = sink.wait_for("run done")
        assert f"job {job['id']}" in end["message"] and "Safe state confirmed" in end["message"]
        # a job that cannot start (its protocol changed since it was submitted) is told too
        d.client.post("/api/pause", {})  # held: the next job waits for the change below
        job2 = d.client.post("/api/jobs", {"protocol": str(proto)})
        proto.write_text(ATTENDED.replace("close the lid", "open the lid"), encoding="utf-8")
        d.client.post("/api/resume", {})
        failed = sink.wait_for("run faulted")
        assert f"job {job2['id']} did not run" in failed["message"]
        assert "`rig clear`" in failed["message"]
        # a power cut while the operator is asked: the next start says what it decided
        d.client.post("/api/clear", {})
        proto.write_text(ATTENDED, encoding="utf-8")
        job3 = d.client.post("/api/jobs", {"protocol": str(proto)})
        d.wait(lambda s: s["prompt"] and s["job"]["id"] == job3["id"], what="the prompt")
        d.kill9()
        d.start()
        back = sink.wait_for("daemon restarted")
        assert f"job {job3['id']}: run " in back["message"] and "wait" in back["message"]
        assert "Safe state at start: generator" in back["message"]
    assert "notifications to json://127.0.0.1:" in d.log_text()


def test_a_restart_is_told_only_when_something_was_interrupted(sink):
    n = notifier(sink.url(), daemon=True)
    n.restarted(["generator outputs off (read back); stage at rest"])  # nothing to say
    n.restarted(["safe state NOT confirmed: stage: no answer",
                 "job 4: run a.h5 interrupted with 3 units finished: resume (unattended)"])
    n.close()
    assert sink.titles() == ["sonorig: daemon restarted, rig NOT confirmed safe"]
    body = sink.messages[0]["message"]
    assert "job 4: run a.h5 interrupted" in body and "before anyone touches" in body


def test_the_daemon_and_rig_run_accept_notify_on_the_command_line():
    import argparse

    from rig.daemon.service import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    assert p.parse_args(["--sim", "--notify", "a", "--notify", "b"]).notify == ["a", "b"]
