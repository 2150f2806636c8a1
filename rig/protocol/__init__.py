"""Protocols: the operator's YAML -> a validated plan of units of work.

``load_protocol(path)`` reads, validates (collecting every problem) and expands a
protocol; the language is documented in docs/protocols.md. What a plan is made of lives
below this package, so the engine needs none of it: the value types and the plan in
`rig.vocabulary`, each step kind in `rig.steps` (re-exported here).
"""

from rig.protocol.errors import ProtocolError
from rig.protocol.load import load_protocol, loads_protocol
from rig.steps import FrequencyResponse, Home, Operator, Prepare, Pull, Tare, Wait
from rig.vocabulary.faults import FAULT_ACTIONS, FAULT_KINDS, FaultPolicy, Interlocks
from rig.vocabulary.plan import Plan, ResumePolicy, Step, Unit
from rig.vocabulary.values import (
    CHANNELS,
    Intruder,
    Plateau,
    Record,
    Vibration,
    auto_rate,
    resolve_auto,
)

__all__ = [
    "CHANNELS", "FAULT_ACTIONS", "FAULT_KINDS", "FaultPolicy", "FrequencyResponse", "Home",
    "Interlocks", "Intruder", "Operator", "Plan", "Plateau", "Prepare", "ProtocolError",
    "Pull", "Record", "ResumePolicy", "Step", "Tare", "Unit", "Vibration", "Wait",
    "auto_rate", "load_protocol", "loads_protocol", "resolve_auto",
]
