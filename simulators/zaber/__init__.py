"""Simulated Zaber ASCII stage: device model, closed-form motion, TCP and pty servers."""

from .axis import ACCEL_FACTOR, SPEED_FACTOR, AxisParams, ZaberAxisSim
from .protocol import lrc
from .transport import ZaberPtyServer, ZaberTcpServer

__all__ = [
    "ACCEL_FACTOR",
    "SPEED_FACTOR",
    "AxisParams",
    "ZaberAxisSim",
    "ZaberPtyServer",
    "ZaberTcpServer",
    "lrc",
]
