"""The rig's NI DAQ: force probe, lid-height sensor and IEPE accelerometer.

`DaqConfig.from_dict` validates the config; `NiDaq(config)` acquires through the real
`nidaqmx` package (local device, or an NI gRPC device server such as the simulator in
`simulators.daq`); `roles` holds the Protocols the engine programs against.
"""

from drivers.daq.calibration import STANDARD_GRAVITY, LidCurve
from drivers.daq.config import AccelConfig, DaqConfig, ForceConfig, LidConfig
from drivers.daq.nidaq import NiDaq
from drivers.daq.roles import Acceleration, Block, BlockSource, Daq, SafeState, Tareable

__all__ = ["STANDARD_GRAVITY", "AccelConfig", "Acceleration", "Block", "BlockSource", "Daq",
           "DaqConfig", "ForceConfig", "LidConfig", "LidCurve", "NiDaq", "SafeState",
           "Tareable"]
