"""Protocols: the operator's YAML -> a validated plan of units of work.

``load_protocol(path)`` reads, validates (collecting every problem) and expands a
protocol; the language is documented in docs/protocols.md.
"""

from rig.protocol.estimate import auto_rate, resolve_auto
from rig.protocol.load import load_protocol, loads_protocol
from rig.protocol.model import (
    CHANNELS,
    FAULT_ACTIONS,
    FAULT_KINDS,
    FaultPolicy,
    FrequencyResponse,
    Home,
    Interlocks,
    Intruder,
    Operator,
    Plan,
    Plateau,
    Prepare,
    ProtocolError,
    Pull,
    Record,
    ResumePolicy,
    Step,
    Tare,
    Unit,
    Vibration,
    Wait,
)

__all__ = [
    "CHANNELS", "FAULT_ACTIONS", "FAULT_KINDS", "FaultPolicy", "FrequencyResponse", "Home",
    "Interlocks", "Intruder", "Operator", "Plan", "Plateau", "Prepare", "ProtocolError",
    "Pull", "Record", "ResumePolicy", "Step", "Tare", "Unit", "Vibration", "Wait",
    "auto_rate", "load_protocol", "loads_protocol", "resolve_auto",
]
