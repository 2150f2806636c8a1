"""The engine's states and the only transitions allowed between them.

Every path ends in ``done``, ``faulted`` or ``idle`` (an interrupted run is idle and
resumable): there is no way to stay "running" after the engine has returned.
"""

from __future__ import annotations

import enum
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


class IllegalTransition(RigError):
    """An event that the current state does not accept (a bug in the caller)."""


class StateMachine:
    """Holds the state; ``fire`` moves it along the table and tells the listeners."""

    def __init__(self, listener: Callable[[State, State, str], None] | None = None) -> None:
        self.state = State.IDLE
        self._listener = listener

    def fire(self, event: str) -> State:
        nxt = TRANSITIONS.get((self.state, event))
        if nxt is None:
            allowed = sorted(e for (s, e) in TRANSITIONS if s is self.state)
            raise IllegalTransition(f"event {event!r} is not allowed in state "
                                    f"{self.state.value!r} (allowed: {', '.join(allowed)})")
        old, self.state = self.state, nxt
        if self._listener is not None:
            self._listener(old, nxt, event)
        return nxt

    def can(self, event: str) -> bool:
        return (self.state, event) in TRANSITIONS
