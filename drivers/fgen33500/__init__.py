"""Keysight/Agilent 33522B function generator: the piezo drive of the rig."""

from drivers.fgen33500.config import GeneratorConfig
from drivers.fgen33500.driver import Generator33500, GeneratorRefused, scpi_number
from drivers.fgen33500.replies import GarbledReply
from drivers.fgen33500.role import ChannelSettings, DriveSettings, Identity, VibrationSource

__all__ = [
    "ChannelSettings",
    "DriveSettings",
    "GarbledReply",
    "Generator33500",
    "GeneratorConfig",
    "GeneratorRefused",
    "Identity",
    "VibrationSource",
    "scpi_number",
]
