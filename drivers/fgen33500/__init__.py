"""Keysight/Agilent 33522B function generator: the piezo drive of the rig (model
``keysight-33500b``; it plays the `drivers.roles.VibrationSource` role)."""

from drivers.fgen33500.config import GeneratorConfig
from drivers.fgen33500.driver import Generator33500, GeneratorRefused, scpi_number
from drivers.fgen33500.replies import GarbledReply

__all__ = [
    "GarbledReply",
    "Generator33500",
    "GeneratorConfig",
    "GeneratorRefused",
    "scpi_number",
]
