"""Simulated Siglent SDG (SDG2042X) function generator: its SCPI dialect over a loopback
socket, on the same SCPI core as the simulated 33522B (`simulators.scpi`).

Tests and the simulated rig (``generator: {model: siglent-sdg}`` in its rig config)
start ``SdgServer``.
"""

from simulators.sdg.instrument import ChannelState, SdgModel, SdgSnapshot
from simulators.sdg.server import SdgServer

__all__ = ["ChannelState", "SdgModel", "SdgServer", "SdgSnapshot"]
