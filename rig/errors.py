"""The project's one exception hierarchy: every error a user can meet derives from RigError.

Messages say what happened and what to do, in the physicist's terms. The exit codes of
every ``rig`` command are here too, so that each face (run, resume, report, validate,
the daemon's client) answers the same failure with the same code.
"""

#: Exit codes of every ``rig`` command (README, "Exit codes").
EXIT_OK = 0  # done, valid, served
EXIT_FAULTED = 1  # the run stopped on a fault; the daemon refused the request
EXIT_INVALID = 2  # bad input: protocol, config, arguments, a missing or damaged file
EXIT_ENVIRONMENT = 3  # the world: no daemon, an instrument that does not answer, disk
#                       full, permission denied, read-only, another writer holds the run
EXIT_INTERNAL = 70  # a bug in sonorig (sysexits' EX_SOFTWARE): the message says where
EXIT_INTERRUPTED = 130  # SIGINT / SIGTERM: the rig is safe and the run resumable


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


class GarbledReply(InstrumentError):
    """A reply that does not parse: line noise, or replies out of step with queries."""


class GeneratorRefused(InstrumentRefused):
    """The function generator queued an error or read back a value other than the one
    sent. ``code``: the first error's code, if it queued one; ``errors``: every (code,
    text) drained from its queue."""

    def __init__(self, message: str, *, code: int | None = None,
                 errors: tuple[tuple[int, str], ...] | list[tuple[int, str]] = ()) -> None:
        super().__init__(message)
        self.code = code
        self.errors = tuple(errors)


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


class StorageError(RigError):
    """The run file or its journal cannot be created, reopened, read or written as asked."""


class DiskFull(StorageError):
    """No space is left (or a file-size limit was reached) where the run is written. What
    was flushed before stays readable; free space, then ``rig resume``."""


class RunLocked(StorageError):
    """Another process writes this run (or has reserved this run's name)."""


class DamagedFile(StorageError):
    """A run file or journal is damaged: truncated, garbled, or not of this run."""


def exit_code_for(exc: BaseException) -> int:
    """The documented exit code for an error that ended a ``rig`` command."""
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, ConfigError | DamagedFile):
        return EXIT_INVALID
    if isinstance(exc, DiskFull | RunLocked | InstrumentError | StorageError | OSError):
        return EXIT_ENVIRONMENT
    if isinstance(exc, RigError):
        return EXIT_FAULTED
    return EXIT_INTERNAL


_OS_ADVICE = {
    "ENOENT": "check the path",
    "EACCES": "check the permissions (ls -l), or choose another place",
    "EPERM": "check the permissions, or choose another place",
    "EROFS": "the file system is read-only: choose another place",
    "ENOSPC": "the disk is full: free space, then try again",
    "EDQUOT": "the disk quota is used up: free space, then try again",
    "EFBIG": "a file-size limit was reached (ulimit -f): raise it, then try again",
    "ECONNREFUSED": "nothing listens there: is the instrument (or the daemon) running?",
    "ETIMEDOUT": "no answer: check the cable, the network and the address",
    "EHOSTUNREACH": "the host cannot be reached: check the network and the address",
    "EISDIR": "a folder was given where a file is expected",
    "ENOTDIR": "a file was given where a folder is expected",
    "EEXIST": "it exists already: choose another name",
}


def explain(exc: BaseException) -> str:
    """One line a physicist can act on: what failed, where, and what to do."""
    import errno

    if isinstance(exc, OSError) and not isinstance(exc, RigError):
        name = errno.errorcode.get(exc.errno or 0, "")
        where = " ".join(str(f) for f in (exc.filename, exc.filename2) if f)
        what = exc.strerror or str(exc) or type(exc).__name__
        advice = _OS_ADVICE.get(name, "")
        return "; ".join(x for x in (f"{what}: {where}" if where else what, advice) if x)
    if isinstance(exc, RigError):
        return str(exc)
    return f"internal error: {type(exc).__name__}: {exc}"
