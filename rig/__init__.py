"""sonorig: control and acquisition software of a sonofluidized granular rheometer."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("sonorig")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"
