"""Which fault an exception is, in the protocol's ``on_fault`` vocabulary."""

from __future__ import annotations

from rig.engine.interlocks import InterlockTrip
from rig.errors import (
    DaqError,
    DiskFull,
    ForceOverload,
    InstrumentError,
    LinkDown,
    RigError,
    StageError,
)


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
    if isinstance(exc, DiskFull):
        return "disk_full"  # always aborts: nothing more can be recorded
    return "error"


def action_for(policy: object, kind: str) -> str:
    """The protocol's action for ``kind`` (the kind's own, else its default); abort
    when there is no policy at all."""
    action = getattr(policy, "action", None)
    if callable(action):
        got = action(kind)
        if got:
            return str(got)
    return "abort"
