"""Which fault an exception is, in the protocol's ``on_fault`` vocabulary."""

from __future__ import annotations

from rig.engine.interlocks import InterlockTrip
from rig.errors import (
    DaqError,
    ForceOverload,
    InstrumentError,
    LinkDown,
    RigError,
    StageError,
)

#: What to do when the protocol names neither the kind nor a default.
DEFAULT_ACTIONS = {"link_lost": "suspend", "overload": "skip_unit", "stage_fault": "abort",
                   "accel_out_of_band": "suspend", "lid_jump": "skip_unit",
                   "daq_fault": "abort", "instrument_fault": "abort", "error": "abort"}


class RunFaulted(RigError):
    """The run stopped on a fault its policy says to abort on."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


def fault_kind(exc: BaseException) -> str:
    if isinstance(exc, InterlockTrip):
        return exc.kind
    if isinstance(exc, ForceOverload):
        return "overload"
    if isinstance(exc, LinkDown):
        return "link_lost"
    if isinstance(exc, StageError):
        return "stage_fault"
    if isinstance(exc, DaqError):
        return "daq_fault"
    if isinstance(exc, InstrumentError):
        return "instrument_fault"
    return "error"


def action_for(policy: object, kind: str) -> str:
    """The protocol's action for ``kind`` (its default, then ours)."""
    if policy is not None:
        action = getattr(policy, "action", None)
        if callable(action):
            got = action(kind)
            if got:
                return str(got)
    return DEFAULT_ACTIONS.get(kind, "abort")
