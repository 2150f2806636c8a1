"""The project's one exception hierarchy: every error a user can meet derives from RigError.

Messages say what happened and what to do, in the physicist's terms.
"""


class RigError(Exception):
    """Base of every error raised by sonorig."""


class ConfigError(RigError):
    """A configuration or protocol value is malformed or out of range."""


class InstrumentError(RigError):
    """An instrument refused, failed or could not be reached."""


class LinkDown(InstrumentError):
    """The connection to an instrument is lost or cannot be opened (retry after reconnecting)."""


class InstrumentRefused(InstrumentError):
    """The instrument rejected or silently changed a setting (clipped, coupled, unknown)."""


class StageError(InstrumentError):
    """A fault or warning of the translation stage."""


class StageStalled(StageError):
    """The stage motor stalled: the load exceeded its force, or the axis is blocked."""


class StageLimit(StageError):
    """A limit switch or a soft limit stopped the stage."""


class StageNotHomed(StageError):
    """The stage has no reference position: home it first."""


class StageDriverDisabled(StageError):
    """The stage's motor driver is disabled (power, temperature or an e-stop)."""


class DaqError(InstrumentError):
    """The data acquisition failed."""


class DaqBufferOverflow(DaqError):
    """The DAQ buffer overflowed: samples were lost because they were not read in time."""


class DaqTimeout(DaqError):
    """The DAQ did not deliver the requested samples in time."""


class DaqChannelError(DaqError):
    """A DAQ channel does not exist or cannot be configured as asked."""


class ForceOverload(DaqError):
    """The force probe read at or beyond its range: the drag exceeds the load cell, or the
    mass M2 lifted off the probe. ``block`` holds the samples read, so none are lost."""

    def __init__(self, message: str, block: object | None = None) -> None:
        super().__init__(message)
        self.block = block
