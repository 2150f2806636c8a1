"""Simulated Keysight/Agilent 33522B function generator: SCPI over a loopback socket.

``python -m`` is not needed: tests and the simulated rig start ``Generator33500Server``.
"""

from simulators.fgen33500.instrument import ChannelState, GeneratorSnapshot, InstrumentModel
from simulators.fgen33500.server import Generator33500Server

__all__ = ["ChannelState", "Generator33500Server", "GeneratorSnapshot", "InstrumentModel"]
