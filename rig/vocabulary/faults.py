"""The protocol's fault vocabulary: the kinds ``on_fault`` names, the actions, the policy,
and the interlock limits (kinds accel_out_of_band, lid_jump) as the protocol sets them.

The parser (``rig.protocol.parse``) fills these in; the engine (``rig.engine.faults``,
``rig.engine.interlocks``) applies them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

FAULT_KINDS = ("link_lost", "overload", "stage_fault", "accel_out_of_band", "lid_jump")
FAULT_ACTIONS = ("suspend", "skip_unit", "abort", "retry")

FaultAction = Literal["suspend", "skip_unit", "abort", "retry"]


@dataclass(frozen=True)
class FaultPolicy:
    by_kind: Mapping[str, FaultAction]
    default: FaultAction = "abort"
    max_retries: int = 1  # "retry" re-runs the unit this many times, then skips it

    def action(self, kind: str) -> FaultAction:
        return self.by_kind.get(kind, self.default)


@dataclass(frozen=True)
class Interlocks:
    """Conditions that trip a fault (kinds accel_out_of_band, lid_jump). A tripped
    condition clears once back inside its limit narrowed by ``hysteresis`` (a fraction)
    for ``settle_s``."""

    accel_rms_min_m_s2: float | None = None  # checked while the drive is on
    accel_rms_max_m_s2: float | None = None
    lid_jump_m: float | None = None  # a lid step larger than this within one block
    settle_s: float = 10.0
    hysteresis: float = 0.1
