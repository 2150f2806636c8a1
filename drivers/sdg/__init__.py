"""Siglent SDG1000X / SDG2000X function generator as the piezo drive (model
``siglent-sdg``; it plays the `drivers.roles.VibrationSource` role)."""

from drivers.sdg.config import SdgConfig
from drivers.sdg.driver import SiglentSdg

__all__ = ["SdgConfig", "SiglentSdg"]
