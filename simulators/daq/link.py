"""The network between the simulated device server and its clients, for fault injection.

A refused link (the server's port closed) needs no help here: the server stops its gRPC
listener. A *silent* link is a pulled cable or a hung host: connections stay open, but
no request gets an answer, so a client learns of it only from its own deadline. Every
RPC passes `LinkGate.wait` first; while the gate is closed it holds the call until the
link comes back, the call's deadline passes, or the server stops.
"""

from __future__ import annotations

import threading

import grpc

_PAST_DEADLINE_S = 1.0
_NO_DEADLINE_S = 1e6  # s: a client deadline beyond this is none


class LinkGate:
    """Open: RPCs pass. Closed: each RPC waits (see the module docstring)."""

    def __init__(self) -> None:
        self._open = threading.Event()
        self._open.set()
        self._stopping = False

    @property
    def is_open(self) -> bool:
        return self._open.is_set()

    def close(self) -> None:
        self._stopping = False
        self._open.clear()

    def open(self) -> None:
        self._open.set()

    def release_all(self) -> None:
        """The server stops: waiting calls end (unanswered) instead of holding threads."""
        self._stopping = True
        self._open.set()

    def wait(self, context: grpc.ServicerContext) -> None:
        """Return when the RPC may be served; abort it if it never reached the server."""
        if self._open.is_set():
            return
        # No deadline reads as None or as a time far beyond threading's limits.
        remaining = context.time_remaining()
        if remaining is not None and remaining > _NO_DEADLINE_S:
            remaining = None
        # Held a little past the client's deadline, so what the client sees is its own
        # DEADLINE_EXCEEDED, as behind a dead network; this status never reaches it.
        self._open.wait(None if remaining is None else remaining + _PAST_DEADLINE_S)
        if self._stopping or not self._open.is_set() or not context.is_active():
            context.abort(grpc.StatusCode.UNAVAILABLE, "the link to the client is down")
