"""The simulated rig: one virtual clock and one packing behind the three instrument servers.

`SimulatedRig(config).start()` serves the function generator (SCPI), the stage (Zaber
ASCII on TCP and a pty) and the DAQ (NI gRPC) on loopback; `.endpoints()` says where.
The DAQ's samples come from `RigPhysics`, which reads the stage's motion and the
generator's output. `python -m simulators.simrig` runs it until SIGINT/SIGTERM.
"""

from simulators.simrig.config import (
    ForceProbe,
    LidSensor,
    PiezoDrive,
    SimConfigError,
    SimRigConfig,
    lid_table,
)
from simulators.simrig.physics import DriveState, Move, RigPhysics, pulls_of
from simulators.simrig.rig import CHANNELS, SimulatedRig
from simulators.simrig.wiring import DEFAULT_RATES, driver_sections

__all__ = [
    "CHANNELS", "DEFAULT_RATES", "DriveState", "ForceProbe", "LidSensor", "Move", "PiezoDrive",
    "RigPhysics", "SimConfigError", "SimRigConfig", "SimulatedRig", "driver_sections",
    "lid_table", "pulls_of",
]
