"""Which fault an exception is, in the protocol's ``on_fault`` vocabulary (the kinds
and their exceptions are `rig.vocabulary.faults`'s), and the action the protocol gives it."""

from __future__ import annotations

from rig.errors import RigError
from rig.vocabulary.faults import fixed_action


class RunFaulted(RigError):
    """The run stopped on a fault its policy says to abort on."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def action_for(policy: object, kind: str) -> str:
    """The protocol's action for ``kind`` (the kind's own, else its default); a kind
    with a fixed action (a full disk) gets that; abort when there is no policy at all."""
    fixed = fixed_action(kind)
    if fixed is not None:
        return fixed
    action = getattr(policy, "action", None)
    if callable(action):
        got = action(kind)
        if got:
            return str(got)
    return "abort"
