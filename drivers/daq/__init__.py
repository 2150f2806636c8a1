"""The rig's NI DAQ: force probe, lid-height sensor and IEPE accelerometer.

`DaqConfig.from_dict` validates the config; `NiDaq(config)` acquires through the real
`nidaqmx` package (local device, or an NI gRPC device server such as the simulator in
`simulators.daq`): the model ``ni-daqmx`` of the rig config, in the `drivers.roles.Daq`
role.
"""

from drivers.daq.calibration import LidCurve
from drivers.daq.config import AccelConfig, DaqConfig, ForceConfig, LidConfig
from drivers.daq.nidaq import NiDaq
from drivers.roles import (
    STANDARD_GRAVITY,
    Acceleration,
    Block,
    BlockSource,
    Daq,
    SafeState,
    Tareable,
)

__all__ = ["STANDARD_GRAVITY", "AccelConfig", "Acceleration", "Block", "BlockSource", "Daq",
           "DaqConfig", "ForceConfig", "LidConfig", "LidCurve", "NiDaq", "SafeState",
           "Tareable"]
