"""The engine's states and the only transitions allowed between them.

Every path ends in ``done``, ``faulted`` or ``idle`` (an interrupted run is idle and
resumable): there is no way to stay "running" after the engine has returned.

Thread safety: the engine's thread moves the state (`StateMachine.fire`); other threads
(a signal handler, the daemon's HTTP threads) ask for a pause, a resume or an abort with
`StateMachine.if_live`, which checks that the run has not ended and records the request
under the same lock as `fire`, so no transition slips between the check and the act.
"""

from __future__ import annotations

import enum
import threading
from collections.abc import Callable

from rig.errors import RigError


class State(enum.StrEnum):
    IDLE = "idle"
    RUNNING = "running"
    PAUSED = "paused"  # at a unit boundary, by request
    SUSPENDED = "suspended"  # by an interlock; resumes by itself when the condition clears
    ABORTING = "aborting"  # putting the rig in its safe state
    FAULTED = "faulted"
    DONE = "done"


#: (state, event) -> next state.
TRANSITIONS: dict[tuple[State, str], State] = {
    (State.IDLE, "start"): State.RUNNING,
    (State.RUNNING, "pause"): State.PAUSED,
    (State.PAUSED, "resume"): State.RUNNING,
    (State.RUNNING, "suspend"): State.SUSPENDED,
    (State.SUSPENDED, "recover"): State.RUNNING,
    (State.RUNNING, "finish"): State.DONE,
    (State.RUNNING, "abort"): State.ABORTING,
    (State.PAUSED, "abort"): State.ABORTING,
    (State.SUSPENDED, "abort"): State.ABORTING,
    (State.RUNNING, "fault"): State.ABORTING,
    (State.SUSPENDED, "fault"): State.ABORTING,
    (State.PAUSED, "fault"): State.ABORTING,
    (State.ABORTING, "faulted"): State.FAULTED,
    (State.ABORTING, "stopped"): State.IDLE,  # interrupted or aborted: resumable
    (State.DONE, "reset"): State.IDLE,
    (State.FAULTED, "reset"): State.IDLE,
}


#: The states of a run that still honours a request (pause, resume, abort); a run that
#: has not started yet honours them too (see `StateMachine.live`).
LIVE = frozenset({State.RUNNING, State.PAUSED, State.SUSPENDED})


class IllegalTransition(RigError):
    """An event that the current state does not accept (a bug in the caller)."""


class StateMachine:
    """Holds the state; ``fire`` moves it along the table and tells the listener.

    The listener is told after the lock is released: it may record events and call into
    other threads' code, which may in turn ask the machine (`if_live`) without deadlock.
    """

    def __init__(self, listener: Callable[[State, State, str], None] | None = None) -> None:
        self.state = State.IDLE
        self.started = False  # any event fired: an idle machine is then a stopped run
        self._listener = listener
        self._lock = threading.Lock()

    def fire(self, event: str) -> State:
        with self._lock:
            old = self.state
            nxt = TRANSITIONS.get((old, event))
            if nxt is None:
                allowed = sorted(e for (s, e) in TRANSITIONS if s is old)
                raise IllegalTransition(f"event {event!r} is not allowed in state "
                                        f"{old.value!r} (allowed: {', '.join(allowed)})")
            self.state, self.started = nxt, True
        self._tell(old, nxt, event)
        return nxt

    def fire_if(self, event: str) -> bool:
        """Fire ``event`` if the state takes it (the check and the move in one step);
        whether it did."""
        with self._lock:
            old = self.state
            nxt = TRANSITIONS.get((old, event))
            if nxt is None:
                return False
            self.state, self.started = nxt, True
        self._tell(old, nxt, event)
        return True

    def can(self, event: str) -> bool:
        with self._lock:
            return (self.state, event) in TRANSITIONS

    def _tell(self, old: State, new: State, event: str) -> None:
        if self._listener is not None:
            self._listener(old, new, event)

    @property
    def live(self) -> bool:
        """The run has not ended: not started yet, running, paused or suspended."""
        return self.state in LIVE or (self.state is State.IDLE and not self.started)

    def if_live(self, act: Callable[[], None]) -> bool:
        """Run ``act`` (quick; it must not fire) and say True while the run is `live`;
        False, and nothing done, once it has ended. Atomic with `fire`: the run cannot
        end between the check and ``act``."""
        with self._lock:
            if not self.live:
                return False
            act()
            return True
