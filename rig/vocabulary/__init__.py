"""The vocabulary the protocol and the engine share, below both.

- `values`: vibration levels, recording policies, plateaus, intruders, and their text;
- `commands`: what a step asks the engine to do;
- `plan`: units of work and the plan the engine runs (`Step` is what every step has);
- `faults`: the fault kinds, actions and policy, and the interlock limits;
- `rig_limits`: what the rig allows (the checks' and estimates' numbers);
- `bounds`: what a protocol may ask for at all.

Nothing here imports the protocol parser, the step kinds or the engine.
"""

from rig.vocabulary.faults import FAULT_ACTIONS, FAULT_KINDS, FaultAction, FaultPolicy, Interlocks
from rig.vocabulary.plan import ORDERS, Plan, ResumePolicy, Step, TimedStep, Unit
from rig.vocabulary.rig_limits import RigLimits
from rig.vocabulary.values import (
    CHANNELS,
    OFF,
    RECORD_OFF,
    WIRE,
    Intruder,
    Plateau,
    Record,
    RecordMode,
    Vibration,
    VibrationKind,
)

__all__ = [
    "CHANNELS", "FAULT_ACTIONS", "FAULT_KINDS", "OFF", "ORDERS", "RECORD_OFF", "WIRE",
    "FaultAction", "FaultPolicy", "Interlocks", "Intruder", "Plan", "Plateau", "Record",
    "RecordMode", "ResumePolicy", "RigLimits", "Step", "TimedStep", "Unit", "Vibration",
    "VibrationKind",
]
