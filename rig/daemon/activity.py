"""What the rig is doing, in one word a person can act on: the state machine's state,
refined by what it does not say (an operator step it waits for, a suspension's cause, a
safe state the instruments did not confirm). `rig status`, the queue and the dashboard
all show this, and the ETA is marked frozen whenever nothing advances."""

from __future__ import annotations

#: Each activity and how a person reads it.
LABELS = {
    "idle": "idle",
    "running": "running",
    "paused": "paused (at a unit boundary, by request)",
    "suspended": "suspended (resumes by itself when the condition clears)",
    "waiting_for_operator": "waiting for the operator",
    "aborting": "aborting (going to the safe state)",
    "faulted": "faulted",
    "safe_state_not_confirmed": "SAFE STATE NOT CONFIRMED",
    "done": "done",
}


def activity(state: str, *, prompt: bool, unsafe: bool) -> str:
    """The activity of a run in engine state ``state`` (``idle`` without a run)."""
    if unsafe:
        return "safe_state_not_confirmed"  # whatever else holds, this comes first
    if prompt:
        return "waiting_for_operator"
    return state if state in LABELS else "running"


def eta_frozen(what: str) -> bool:
    """True when the rig time does not advance, so an ETA would be a count-down of
    nothing: it is shown as frozen."""
    return what != "running"
