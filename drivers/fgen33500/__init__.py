"""Keysight/Agilent 33522B function generator: the piezo drive of the rig (model
``keysight-33500b``; it plays the `drivers.roles.VibrationSource` role)."""

from drivers.fgen33500.config import GeneratorConfig
from drivers.fgen33500.driver import Generator33500, scpi_number
from rig.errors import GarbledReply, GeneratorRefused

__all__ = [
    "GarbledReply",
    "Generator33500",
    "GeneratorConfig",
    "GeneratorRefused",
    "scpi_number",
]
