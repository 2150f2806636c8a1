"""Operator requests racing the worker thread: a pause or an abort sent (from another
thread, as the HTTP server does) at the moments when the worker's state changes under
it. Each test holds the worker at one such moment with a hook, no sleep:

- *starting*: the queue has marked the job running, its engine does not exist yet
  (the hook: the broadcaster told that a new run starts);
- *ending*: the engine's run is over (its last event, the safe-state summary, is being
  published), the worker has not let go of it yet.

What the daemon answers must be what then happens: an abort accepted ends the job
aborted, an abort refused (409) leaves the job and the queue as they were; a pause that
says the job pauses is followed by the job pausing.
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable
from typing import Any

import pytest

from rig.daemon.rigs import RigHandle
from rig.daemon.state import StateDB
from rig.daemon.stream import Broadcaster
from rig.daemon.worker import Refused, Worker

ONE_PULL = """\
protocol: race
seed: 1
steps:
  - pull: {intruder: wire, velocity: 1 mm/s, distance: 1 mm, vibration: 0 %,
           record: {force: auto}}
"""

WAIT_S = 60.0  # bound of every wait on the worker (a hang fails, it does not stall)


class HookedBus(Broadcaster):
    """A broadcaster that calls the test's hooks in the publishing thread (the engine's
    or the worker's), and lets the test wait for what was published."""

    def __init__(self) -> None:
        super().__init__()
        self.on_publish: Callable[[str, Any], None] | None = None
        self.on_clear_run: Callable[[], None] | None = None
        self.seen: list[tuple[str, Any]] = []
        self._cv = threading.Condition()

    def publish(self, kind: str, data: Any) -> None:
        super().publish(kind, data)
        with self._cv:
            self.seen.append((kind, data))
            self._cv.notify_all()
        if self.on_publish is not None:
            self.on_publish(kind, data)

    def clear_run(self) -> None:
        super().clear_run()
        if self.on_clear_run is not None:
            self.on_clear_run()

    def event_seen(self, kind: str) -> bool:
        return any(k == "event" and d["kind"] == kind for k, d in self.seen)

    def wait_for(self, predicate: Callable[[], bool], what: str) -> None:
        with self._cv:
            if not self._cv.wait_for(predicate, WAIT_S):
                raise AssertionError(f"timed out waiting for {what}")


def from_another_thread(request: Callable[[], str]) -> tuple[str, str]:
    """``request()`` sent from a thread of its own, as an HTTP thread sends it:
    ("ok", message), ("refused", why) or ("error", what was raised)."""
    out: list[tuple[str, str]] = []

    def send() -> None:
        try:
            out.append(("ok", request()))
        except Refused as exc:
            out.append(("refused", str(exc)))
        except Exception as exc:  # an HTTP 500
            out.append(("error", f"{type(exc).__name__}: {exc}"))

    th = threading.Thread(target=send, name="test-http")
    th.start()
    th.join(WAIT_S)
    return out[0] if out else ("error", "the request never returned (deadlock)")


@pytest.fixture(scope="module")
def rig():
    with RigHandle(sim=True, sim_seed=0) as handle:
        yield handle


@pytest.fixture
def daemon(tmp_path, rig):
    proto = tmp_path / "race.yaml"
    proto.write_text(ONE_PULL, encoding="utf-8")
    db = StateDB(tmp_path / "daemon.sqlite")
    bus = HookedBus()
    worker = Worker(db, rig, bus, tmp_path / "runs")
    sha = hashlib.sha256(ONE_PULL.encode()).hexdigest()
    job = db.submit(str(proto), "race", sha, {}, units_total=1)
    yield worker, bus, job["id"]
    worker.stop("test over")
    db.close()


def finished(worker: Worker, bus: HookedBus, jid: int) -> dict[str, Any]:
    bus.wait_for(lambda: worker.db.job(jid)["status"] not in ("queued", "running"),
                 f"job {jid} to end")
    return worker.db.job(jid)


def test_an_abort_while_the_job_starts_is_not_lost(daemon):
    worker, bus, jid = daemon
    answers: list[tuple[str, str]] = []

    def starting() -> None:  # in the worker's thread: the job is running, no engine yet
        assert worker.db.job(jid)["status"] == "running"
        answers.append(from_another_thread(lambda: worker.abort("abort while starting")))

    bus.on_clear_run = starting
    worker.start()
    job = finished(worker, bus, jid)
    assert len(answers) == 1
    answer, message = answers[0]
    # the queue said the job was running: an abort of it is accepted and honoured
    assert answer == "ok", message
    assert job["status"] == "aborted", job
    assert "abort while starting" in job["reason"]
    assert not bus.event_seen("unit_start")  # stopped before its first unit
    assert worker.held


def test_an_abort_after_the_run_ended_is_refused_not_claimed(daemon):
    worker, bus, jid = daemon
    answers: list[tuple[str, str]] = []

    def ending(kind: str, data: Any) -> None:  # in the engine's thread, the run over
        if (kind == "event" and data["kind"] == "safe_state"
                and data["message"].startswith("rig ") and not answers):
            answers.append(from_another_thread(lambda: worker.abort("abort too late")))

    bus.on_publish = ending
    worker.start()
    job = finished(worker, bus, jid)
    assert len(answers) == 1
    answer, message = answers[0]
    assert answer in ("ok", "refused"), message  # never an internal error
    if answer == "ok":  # what the operator was told must be what happened
        assert job["status"] == "aborted", (message, job)
    else:
        assert job["status"] == "done" and not worker.held, (message, job)
        assert "nothing to abort" in message


def test_a_pause_while_the_job_starts_says_the_job_pauses_and_it_does(daemon):
    worker, bus, jid = daemon
    answers: list[tuple[str, str]] = []

    def starting() -> None:
        answers.append(from_another_thread(worker.pause))

    bus.on_clear_run = starting
    worker.start()
    bus.wait_for(lambda: bus.event_seen("paused"), "the job to pause")
    assert answers and answers[0][0] == "ok", answers
    assert f"job {jid} pauses at its next unit boundary" in answers[0][1]
    worker.resume()
    assert finished(worker, bus, jid)["status"] == "done"


def test_a_pause_after_the_run_ended_does_not_say_the_job_pauses(daemon):
    worker, bus, jid = daemon
    answers: list[tuple[str, str]] = []

    def ending(kind: str, data: Any) -> None:
        if (kind == "event" and data["kind"] == "safe_state"
                and data["message"].startswith("rig ") and not answers):
            answers.append(from_another_thread(worker.pause))

    bus.on_publish = ending
    worker.start()
    job = finished(worker, bus, jid)
    assert job["status"] == "done" and not bus.event_seen("paused")
    answer, message = answers[0]
    assert answer == "ok" and worker.held, message  # the queue is held all the same
    assert "pauses at its next unit boundary" not in message, message
