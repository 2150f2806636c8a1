"""Server-sent events for dashboards: every event is serialised once, then offered to
each subscriber's bounded queue. A full queue drops the event (and counts it): a slow or
stalled browser never makes the engine's thread wait.

Traces are decimated before they get here: the worker publishes one ``sample`` per
display tick (``SAMPLE_HZ``), whatever the DAQ rate, and keeps only the last
``HISTORY`` samples for a page that connects late.
"""

from __future__ import annotations

import collections
import json
import queue
import threading
from typing import Any

QUEUE_MAX = 256  # events a subscriber may lag behind before its events are dropped
HISTORY = 600  # samples replayed to a new subscriber (one minute at SAMPLE_HZ)
SAMPLE_HZ = 10.0
EVENTS_KEPT = 100  # engine events replayed to a new subscriber


def encode(kind: str, data: Any) -> bytes:
    """One SSE frame: ``event: kind`` and its JSON on one ``data:`` line."""
    body = json.dumps(data, separators=(",", ":"), default=str)
    return f"event: {kind}\ndata: {body}\n\n".encode()


class Subscriber:
    def __init__(self, maxsize: int) -> None:
        self.queue: queue.Queue[bytes] = queue.Queue(maxsize)
        self.dropped = 0

    def offer(self, frame: bytes) -> None:
        try:
            self.queue.put_nowait(frame)
        except queue.Full:
            self.dropped += 1


class Broadcaster:
    """Fan-out of events to subscribers; thread safe; ``publish`` never blocks."""

    def __init__(self, queue_max: int = QUEUE_MAX) -> None:
        self._lock = threading.Lock()
        self._subs: list[Subscriber] = []
        self._samples: collections.deque[bytes] = collections.deque(maxlen=HISTORY)
        self._events: collections.deque[bytes] = collections.deque(maxlen=EVENTS_KEPT)
        self._points: collections.deque[bytes] = collections.deque(maxlen=HISTORY)
        self.queue_max = queue_max
        self.published = 0

    def publish(self, kind: str, data: Any) -> None:
        frame = encode(kind, data)
        with self._lock:
            self.published += 1
            if kind == "sample":
                self._samples.append(frame)
            elif kind == "point":
                self._points.append(frame)
            elif kind != "status":
                self._events.append(frame)
            subs = list(self._subs)
        for s in subs:
            s.offer(frame)

    def subscribe(self) -> Subscriber:
        sub = Subscriber(self.queue_max + HISTORY * 2 + EVENTS_KEPT)
        with self._lock:
            for frame in (*self._events, *self._points, *self._samples):
                sub.queue.put_nowait(frame)
            self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        with self._lock:
            if sub in self._subs:
                self._subs.remove(sub)

    def clear_run(self) -> None:
        """A new run starts: its traces and mu_eff points replace the last run's."""
        with self._lock:
            self._samples.clear()
            self._points.clear()

    @property
    def subscribers(self) -> int:
        with self._lock:
            return len(self._subs)

    def dropped(self) -> int:
        with self._lock:
            return sum(s.dropped for s in self._subs)
