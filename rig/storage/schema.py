"""The run file's layout: every group, dataset and attribute, with its units and meaning.

This module is the one place where the run file's names are spelled. The writer
(`runfile.py`, `datasets.py`), the recorder (`rig.acquisition`), the engine, every reader
(`rig.storage.reader`, `rig.report`, the engine's resume) and the tests use these names;
the layout section of docs/run-file.md is generated from it
(``python -m rig.storage --write docs/run-file.md``) and a test checks that the
committed text is what this module generates.

Each name is a `str` (an `Attr` or a `Field`), so it is used as the name itself::

    from rig.storage.schema import Attempt, Entry, attempt_path
    h5[Entry.PATH].attrs[Entry.STATUS]
    h5[attempt_path(uid, 1)].attrs[Attempt.STATUS]

and carries its ``units`` (SI; "" for none), ``meaning`` and, where NeXus defines it,
``nexus`` (the base class that does). Every group has an ``NX_class`` attribute (its
class here) and every dataset a ``units`` attribute.

Names are frozen: run files written since the first version carry them and must go on
opening. A new name may be added; a name is never renamed or given another meaning.
(`tests/data/format1-tiny.h5`, written before this module existed, is read by the suite.)
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import ClassVar, Self

from rig.errors import StorageError

# ---- names that carry their meaning -----------------------------------------------------


class Name(str):
    """A name in the run file (a `str`) with what it holds."""

    meaning: str
    units: str
    nexus: str  # the NeXus base class that defines it, "" for sonorig's own

    def __new__(cls, name: str, meaning: str, units: str = "", *, nexus: str = "") -> Self:
        self = super().__new__(cls, name)
        self.meaning = meaning
        self.units = units
        self.nexus = nexus
        return self

    def __reduce__(self) -> tuple[type[str], tuple[str]]:  # pickles as the plain name
        return (str, (str(self),))


class Attr(Name):
    """An attribute of a group or dataset; ``units`` are those of its value."""


class Field(Name):
    """A dataset: ``dtype`` as written ("text" is a variable-length UTF-8 string written
    once; "S<n>" fixed-length UTF-8 of at most n bytes, appendable under SWMR)."""

    dtype: str

    def __new__(cls, name: str, meaning: str, units: str = "", *, nexus: str = "",
                dtype: str = "f8") -> Self:
        self = super().__new__(cls, name, meaning, units, nexus=nexus)
        self.dtype = dtype
        return self

    @property
    def width(self) -> int:
        """The byte width of a fixed-length text field."""
        if not self.dtype.startswith("S"):
            raise StorageError(f"{self}: {self.dtype} is not fixed-length text")
        return int(self.dtype[1:])


class Node:
    """A group (or a kind of dataset) of the run file: its path, with ``<placeholders>``
    for names chosen at run time, its NeXus class and what it holds. Its `Attr` and
    `Field` members, in the order written here, are its attributes and datasets."""

    PATH: ClassVar[str]
    NX_CLASS: ClassVar[str]  # "" for a dataset
    MEANING: ClassVar[str]

    @classmethod
    def basename(cls) -> str:
        """The group's name in its parent (the last part of its path)."""
        return cls.PATH.rsplit("/", 1)[-1]

    @classmethod
    def at(cls, name: str) -> str:
        """The path of ``name`` in this group (e.g. Events.at(Events.MESSAGE))."""
        return f"{cls.PATH.rstrip('/')}/{name}"

    @classmethod
    def names(cls) -> list[Name]:
        return [v for v in vars(cls).values() if isinstance(v, Name)]

    @classmethod
    def attrs(cls) -> list[Attr]:
        return [v for v in cls.names() if isinstance(v, Attr)]

    @classmethod
    def fields(cls) -> list[Field]:
        return [v for v in cls.names() if isinstance(v, Field)]

    @classmethod
    def all_names(cls) -> list[Name]:
        """Its names and those of the nodes it extends (a Protocol is a Note ...)."""
        bases = [b for b in reversed(cls.__mro__) if issubclass(b, Node) and b is not Node]
        return [n for b in bases for n in b.names()]

    @classmethod
    def declared(cls, name: str, kind: type[Name] = Attr) -> Name | None:
        """The declaration of attribute (or, with kind=Field, dataset) ``name`` of this
        node: itself, or the template (``param_<name>``, ``<key>`` ...) it fits."""
        for n in cls.all_names():
            if not isinstance(n, kind):
                continue
            if n == name:
                return n
            if "<" in n and name.startswith(n.split("<", 1)[0]):
                if n == Attempt.SUMMARY and not any(
                        name == Summary.attr(k) for k in Summary.attrs()):
                    continue  # a summary key must be one of Summary's
                return n
        if kind is Attr and name == (UNITS if not cls.NX_CLASS else NX_CLASS):
            return UNITS if not cls.NX_CLASS else NX_CLASS
        return None


#: Every group has one (the root may not); its value is the node's NX_CLASS.
NX_CLASS = Attr("NX_class", "the group's NeXus base class", nexus="NXobject")
#: Every dataset has one ("" when its values have no unit).
UNITS = Attr("units", "SI units of the dataset's values, '' for none", nexus="NXobject")

# ---- the file and its entry -------------------------------------------------------------


class Root(Node):
    PATH = "/"
    NX_CLASS = "NXroot"
    MEANING = "the HDF5 file; the NeXus default chain starts here"
    DEFAULT = Attr("default", "'entry': the NXentry to show", nexus="NXroot")
    CREATOR = Attr("creator", "'sonorig <version>'", nexus="NXroot")
    HDF5_VERSION = Attr("HDF5_Version", "the HDF5 library that created the file",
                        nexus="NXroot")
    H5PY_VERSION = Attr("h5py_version", "the h5py that created the file", nexus="NXroot")
    FILE_TIME = Attr("file_time", "when the file was created (ISO 8601, UTC)",
                     nexus="NXroot")


class Entry(Node):
    PATH = "/entry"
    NX_CLASS = "NXentry"
    MEANING = "the run"
    RUN_ID = Attr("run_id", "the run's name: the run file's stem when it was created; the "
                  "journal names the same run id")
    TITLE = Attr("title", "the protocol's name")
    START_TIME = Attr("start_time", "when the file was created (ISO 8601, UTC)")
    STATUS = Attr("status", "running while written, then the session's outcome: done, "
                  "faulted, interrupted, aborted")
    REASON = Attr("reason", "why the session ended, at close")
    END_TIME = Attr("end_time", "when the last session closed the file (ISO 8601, UTC)")
    COMPRESSION = Attr("compression", "the filter of every appendable dataset: gzip1, "
                       "lzf or none")
    RESUMES = Attr("resumes", "times the file was reopened (rig resume)")
    DEFAULT = Attr("default", "'data': the NXdata to plot, once a unit ended done with a "
                   "channel to show", nexus="NXentry")
    HOST = Attr("host", "the host that created the file")
    PYTHON = Attr("python", "the Python version that created the file")
    SIM = Attr("sim", "True when the run was on the simulated rig (rig run --sim)")
    SIM_SEED = Attr("sim_seed", "the simulated rig's noise seed (--sim-seed)")
    SIM_CONFIG = Attr("sim_config", "the simulated rig's config file (--sim-config), '' "
                      "for the default")
    # The same values as NeXus fields, for NeXus readers (the attributes above stay: they
    # are what run files have always held)
    TITLE_FIELD = Field("title", "= @title", nexus="NXentry", dtype="text")
    START_TIME_FIELD = Field("start_time", "= @start_time", nexus="NXentry", dtype="text")
    END_TIME_FIELD = Field("end_time", "= @end_time, written at every close", nexus="NXentry",
                           dtype="text")
    ENTRY_IDENTIFIER = Field("entry_identifier", "= @run_id", nexus="NXentry", dtype="text")
    PROGRAM_NAME = Field("program_name", "'sonorig', with @version", nexus="NXentry",
                         dtype="text")


class Note(Node):
    """A text kept verbatim (NXnote): the protocol, the rig config."""

    PATH = "<note>"
    NX_CLASS = "NXnote"
    MEANING = "a text kept verbatim"
    DATA = Field("data", "the text, verbatim", nexus="NXnote", dtype="text")
    TYPE = Attr("type", "its media type: text/yaml")
    FILE_NAME = Attr("file_name", "the file it was read from, as given")
    TYPE_FIELD = Field("type", "= @type", nexus="NXnote", dtype="text")
    FILE_NAME_FIELD = Field("file_name", "= @file_name", nexus="NXnote", dtype="text")


class Protocol(Note):
    PATH = "/entry/protocol"
    MEANING = "the protocol, as it was when the run started"
    SHA256 = Attr("sha256", "sha256 of the protocol text (hex); rig resume checks it")
    NAME = Attr("name", "the protocol's name")


class Software(Node):
    PATH = "/entry/software"
    NX_CLASS = "NXcollection"
    MEANING = "what wrote the file, at its creation"
    PROGRAM_NAME = Attr("program_name", "'sonorig'")
    VERSION = Attr("version", "rig.__version__")
    PYTHON = Attr("python", "Python version")
    PYTHON_IMPLEMENTATION = Attr("python_implementation", "e.g. CPython")
    NUMPY = Attr("numpy", "numpy version")
    H5PY = Attr("h5py", "h5py version")
    HDF5 = Attr("hdf5", "HDF5 library version")
    HOST = Attr("host", "host name")
    PLATFORM = Attr("platform", "platform.platform()")
    USER = Attr("user", "user name ('' when there is none)")
    PID = Attr("pid", "process id")


class Instrument(Node):
    PATH = "/entry/instrument"
    NX_CLASS = "NXinstrument"
    MEANING = "the rig: its config, calibrations and each instrument's identity"


class RigConfig(Note):
    PATH = "/entry/instrument/rig_config"
    MEANING = "the rig config, as it was when the run started"


class Calibrations(Node):
    PATH = "/entry/instrument/calibrations"
    NX_CLASS = "NXcollection"
    MEANING = "the calibrations in use at the start"
    CALIBRATION = Attr("<name>", "one calibration (e.g. force, lid, accel) as JSON")


class Identity(Node):
    PATH = "/entry/instrument/<role>"
    NX_CLASS = "NXcollection"
    MEANING = "one instrument's identity as it answered (role: generator, stage, daq)"
    KEY = Attr("<key>", "what the instrument said of itself: model, serial, firmware, "
               "vendor ...")


class Plan(Node):
    PATH = "/entry/plan"
    NX_CLASS = "NXcollection"
    MEANING = "the expanded protocol: one row per planned unit"
    SEED = Attr("seed", "the seed of a shuffled order ('none' without one)")
    ORDER = Attr("order", "the sweep order: sequential, shuffled ...")
    N_UNITS = Attr("n_units", "number of planned units")
    UNIT_ID = Field("unit_id", "the unit's stable id (e.g. u0011-s1-vib0pct-v10ums-r2)",
                    dtype="text")
    INDEX = Field("index", "the unit's index in the plan", dtype="i8")
    LABEL = Field("label", "what the unit does, for people", dtype="text")
    PARAMS = Field("params", "the unit's parameters (JSON)", dtype="text")


class Table(Node):
    """Any table: a group of appendable datasets of the same length, one per column."""

    PATH = "<table>"
    NX_CLASS = "NXcollection"
    MEANING = "a table: one appendable dataset per column, all of the same length"
    KIND = Attr("kind", "'table'")
    FIELDS = Attr("fields", "the column names (JSON list), in order")


class Events(Table):
    PATH = "/entry/events"
    MEANING = ("one row per thing that happened: a trip, recovery, retry, decision, drive "
               "change, resume (the kinds are listed below the layout)")
    KIND_FIELD = Field("kind", "what happened: fault, suspended, drive, safe_state ...",
                       dtype="S32")
    MESSAGE = Field("message", "what happened, for people (cut at 512 bytes)", dtype="S512")
    T_S = Field("t_s", "DAQ time (NaN outside an acquisition)", "s")
    WALL_TIME = Field("wall_time", "wall time (ISO 8601, UTC)", dtype="S32")
    UNIT_ID = Field("unit_id", "the unit it happened in ('' outside a unit)", dtype="S128")
    DATA = Field("data", "the event's values (JSON, cut at 2048 bytes)", dtype="S2048")


class Units(Node):
    PATH = "/entry/units"
    NX_CLASS = "NXcollection"
    MEANING = "every unit run so far, one group per unit id"


class Unit(Node):
    PATH = "/entry/units/<unit id>"
    NX_CLASS = "NXcollection"
    MEANING = "one unit: one group per attempt"
    UNIT_ID = Attr("unit_id", "the unit's id")
    ATTEMPTS = Attr("attempts", "number of attempts started")


class Attempt(Node):
    PATH = "/entry/units/<unit id>/attempt<n>"
    NX_CLASS = "NXsubentry"
    MEANING = ("one attempt of a unit (n = 1, 2 ...): a unit run again after a resume or "
               "a retry gets a new one; nothing written is changed")
    UNIT_ID = Attr("unit_id", "the unit's id")
    ATTEMPT = Attr("attempt", "n")
    LABEL = Attr("label", "what the unit does, for people")
    INDEX = Attr("index", "the unit's index in the plan")
    START_TIME = Attr("start_time", "when the attempt started (ISO 8601, UTC)")
    END_TIME = Attr("end_time", "when it ended (ISO 8601, UTC)")
    STATUS = Attr("status", "running, then done, 'failed: <fault kind>' or interrupted")
    SUPERSEDED = Attr("superseded", "why an attempt the file called done (or running) was "
                      "marked interrupted on a resume: the journal did not say it ended")
    PARAMS = Attr("params", "the unit's parameters (JSON)")
    PARAM = Attr("param_<name>", "each parameter of the unit, and its label and attempt")
    SUMMARY = Attr("summary_<key>", "what the engine measured, at the unit's end: the keys "
                   "are listed under Summary")

    @staticmethod
    def param(name: str) -> str:
        """The attribute of the unit's parameter ``name``."""
        return f"param_{name}"


class Summary(Node):
    """The keys of the ``summary_<key>`` attributes of an attempt (the engine passes the
    keys; `UnitWriter.end` writes ``summary_<key>``)."""

    PATH = "/entry/units/<unit id>/attempt<n>@summary_<key>"
    NX_CLASS = ""
    MEANING = "what the engine measured during the attempt, written at its end"
    PREFIX: ClassVar[str] = "summary_"
    T_END_S = Attr("t_end_s", "DAQ time at the attempt's end", "s")
    COMMANDED_VELOCITY = Attr("commanded_velocity", "the pull's velocity as the stage set it "
                              "(after its quantisation)", "m/s")
    START_POSITION = Attr("start_position", "stage position at the pull's start", "m")
    END_POSITION = Attr("end_position", "stage position at the pull's end", "m")
    TRAVEL = Attr("travel", "end_position - start_position", "m")
    PULL_DURATION = Attr("pull_duration", "the pull's duration, to rest", "s")
    INTRUDER = Attr("intruder", "wire or bead")
    BEAD_DIAMETER = Attr("bead_diameter", "the bead's diameter, 0 for the wire", "m")
    DRIVE_VPP = Attr("drive_vpp", "the generator's amplitude, as read back", "V")
    DRIVE_FRACTION = Attr("drive_fraction", "drive_vpp over the rig's maximum drive")
    DRIVE_FREQUENCY = Attr("drive_frequency", "the drive's frequency (0 with the drive off)",
                           "Hz")
    LATE_MEAN_FORCE = Attr("late_mean_force", "mean force over the pull's second half: a "
                           "quick look for displays (the report finds the steady window)",
                           "N")
    TARE_N = Attr("tare_n", "the tare offset after this tare", "N")
    TARE_DURATION = Attr("tare_duration", "samples the tare averaged, in time", "s")
    TARE_SETTLE = Attr("tare_settle", "how long the force took to settle before it", "s")
    TARE_STDERR = Attr("tare_stderr", "standard error of the tare in use (its mean's error, "
                       "blocking): part of every later pull's force error", "N")

    @classmethod
    def attr(cls, key: str) -> str:
        """The attempt attribute of summary ``key``: ``summary_<key>``."""
        return f"{cls.PREFIX}{key}"


class Channel(Node):
    """A channel: a 1-D, chunked, compressed, appendable dataset (maxshape (None,))."""

    PATH = "/entry/units/<unit id>/attempt<n>/<channel>"
    NX_CLASS = ""
    MEANING = ("a channel: 1-D, chunked, compressed, appendable; sample i is at "
               "t0_s + i / rate_hz")
    UNITS = UNITS
    KIND = Attr("kind", "raw, mean, min, max, snapshot, fault evidence (a channel); time "
                "(the timestamps of an irregular one)")
    T0_S = Attr("t0_s", "DAQ time of sample 0: the time of the channel's own first "
                "sample, not the step's start", "s")
    RATE_HZ = Attr("rate_hz", "stored samples per second (absent when irregular)", "Hz")
    TIME = Attr("time", "an irregular channel's dataset of timestamps, <channel>_time (s)")
    HARDWARE_RATE_HZ = Attr("hardware_rate_hz", "the DAQ's rate for this sensor", "Hz")
    DECIMATION = Attr("decimation", "decimated: m, hardware samples per stored value")
    REQUESTED_RATE_HZ = Attr("requested_rate_hz", "decimated: the rate asked for", "Hz")
    INTERVAL_S = Attr("interval_s", "decimated: m / hardware_rate_hz", "s")
    TIME_REFERENCE = Attr("time_reference", "'interval start': a decimated value covers "
                          "[t0_s + i/rate_hz, t0_s + (i+1)/rate_hz)")
    LAST_INTERVAL_N = Attr("last_interval_n", "decimated (on the mean): hardware samples in "
                           "the last, possibly shorter, interval")
    SEGMENTS = Attr("segments", "snapshot: the table of its segments, <channel>_snapshots")
    EVERY_S = Attr("every_s", "snapshot: one segment every every_s of DAQ time", "s")
    LENGTH_S = Attr("length_s", "snapshot: each segment's length", "s")


class StatsTable(Table):
    PATH = "/entry/units/<unit id>/attempt<n>/<channel>_stats"
    MEANING = "the stats policy: one row per interval of round(interval_s * R) samples"
    T0_S = Attr("t0_s", "DAQ time of the first sample", "s")
    HARDWARE_RATE_HZ = Attr("hardware_rate_hz", "the DAQ's rate for this sensor", "Hz")
    INTERVAL_S = Attr("interval_s", "each row's interval", "s")
    REQUESTED_INTERVAL_S = Attr("requested_interval_s", "the interval asked for", "s")
    SAMPLES_PER_INTERVAL = Attr("samples_per_interval", "hardware samples per row")
    TIME_REFERENCE = Attr("time_reference", "'interval start': t is the interval's start")
    T = Field("t", "the interval's start (DAQ time)", "s")
    MEAN = Field("mean", "mean over the interval", "<channel's>")
    RMS = Field("rms", "root mean square over the interval", "<channel's>")
    MIN = Field("min", "minimum over the interval", "<channel's>")
    MAX = Field("max", "maximum over the interval", "<channel's>")
    N = Field("n", "samples in the interval", dtype="i8")


class SnapshotsTable(Table):
    PATH = "/entry/units/<unit id>/attempt<n>/<channel>_snapshots"
    MEANING = "the snapshot policy's segments, stored back to back in <channel>"
    DATA = Attr("data", "the channel holding the samples")
    EVERY_S = Attr("every_s", "one segment every every_s of DAQ time", "s")
    LENGTH_S = Attr("length_s", "each segment's length", "s")
    T_S = Field("t_s", "time of the segment's first sample (DAQ time)", "s")
    INDEX = Field("index", "its first sample in <channel>", dtype="i8")
    N = Field("n", "its samples", dtype="i8")
    RMS = Field("rms", "its root mean square", "m/s^2")


class InterlockAccel(Table):
    PATH = "/entry/units/<unit id>/attempt<n>/interlock_accel"
    MEANING = ("the accelerometer checks of the vibration band, at full drive, in phases "
               "that take no snapshots of their own")
    T = Field("t", "DAQ time of the check", "s")
    RMS = Field("rms", "the snapshot's root mean square", "m/s^2")


class FrequencyResponse(Table):
    PATH = "/entry/units/<unit id>/attempt<n>/frequency_response"
    MEANING = "a frequency response: one row per drive frequency"
    FREQUENCY = Field("frequency", "the drive frequency", "Hz")
    RMS = Field("rms", "the accelerometer's root mean square at it", "m/s^2")


class Exit(Node):
    PATH = "/entry/exit"
    NX_CLASS = "NXcollection"
    MEANING = "written at every close: the last session's outcome"
    STATUS = Attr("status", "= /entry@status")
    REASON = Attr("reason", "= /entry@reason")
    END_TIME = Attr("end_time", "when the session closed the file (ISO 8601, UTC)")
    COUNTS = Attr("counts", "the session's counts (JSON): done, skipped, retries, "
                  "suspensions, trips")
    COUNT = Attr("count_<name>", "each count (rig.storage.units_done counts over every "
                 "session)")

    @staticmethod
    def count(name: str) -> str:
        """The attribute of count ``name``: ``count_<name>``."""
        return f"count_{name}"


class Data(Node):
    PATH = "/entry/data"
    NX_CLASS = "NXdata"
    MEANING = ("the default plot: the force of the last pull that ended done (else the "
               "best channel of the last attempt that ended done), linked, not copied; an "
               "attempt a resume marks superseded stays shown until the next one ends")
    SIGNAL = Attr("signal", "the name of the linked channel", nexus="NXdata")
    AXES = Attr("axes", "'.': plotted against the sample index, no axis dataset (a time "
                "axis would double a long raw channel); sample i is at t0_s + i / rate_hz",
                nexus="NXdata")
    LINK = Field("<channel>", "a soft link to the channel (e.g. pull_force): the same "
                 "dataset, with its attributes", "<channel's>", nexus="NXdata")


#: The layout, in the order the docs show it.
LAYOUT: tuple[type[Node], ...] = (
    Root, Entry, Protocol, Software, Instrument, RigConfig, Calibrations, Identity, Plan,
    Events, Units, Unit, Attempt, Summary, Channel, Table, StatsTable, SnapshotsTable,
    InterlockAccel, FrequencyResponse, Exit, Data)

# ---- paths ------------------------------------------------------------------------------


def node_of(path: str, *, group: bool) -> type[Node] | None:
    """The node of the layout that the object at ``path`` (a group, or a dataset with
    group=False) is, None when the layout has no place for it. Datasets in a group the
    layout lists fields of (the plan, the events, a note ...) are that group's fields:
    check them with ``node_of(parent).declared(name, Field)``."""
    parts = [p for p in path.split("/") if p]
    units = [p for p in Units.PATH.split("/") if p]
    if not group:
        if parts[:len(units)] == units and len(parts) == len(units) + 3:
            return Channel  # /entry/units/<unit id>/attempt<n>/<channel>
        return None
    fixed = {n.PATH: n for n in LAYOUT if "<" not in n.PATH and n.NX_CLASS}
    here = "/" + "/".join(parts)
    if here in fixed:
        return fixed[here]
    if parts[:-1] == [p for p in Instrument.PATH.split("/") if p]:
        return Identity
    if parts[:len(units)] == units:
        depth = len(parts) - len(units)
        if depth == 1:
            return Unit
        if depth == 2 and attempt_number(parts[-1]) is not None:
            return Attempt
        if depth == 3:
            name = parts[-1]
            for table in (InterlockAccel, FrequencyResponse):
                if name == table.basename():
                    return table
            if name.endswith(STATS_SUFFIX):
                return StatsTable
            if name.endswith(SNAPSHOTS_SUFFIX):
                return SnapshotsTable
            return Table
    return None



def safe_name(name: str) -> str:
    """``name`` as an HDF5 link name ("/" becomes "_")."""
    if not name or name in (".", ".."):
        raise StorageError(f"invalid HDF5 name {name!r}")
    return name.replace("/", "_")


ATTEMPT_PREFIX = "attempt"


def unit_path(unit_id: str) -> str:
    """/entry/units/<unit id>."""
    return f"{Units.PATH}/{safe_name(unit_id)}"


def attempt_name(n: int) -> str:
    """attempt<n>."""
    return f"{ATTEMPT_PREFIX}{int(n)}"


def attempt_path(unit_id: str, n: int) -> str:
    """/entry/units/<unit id>/attempt<n>."""
    return f"{unit_path(unit_id)}/{attempt_name(n)}"


def attempt_number(name: str) -> int | None:
    """n of a group named attempt<n>, None for any other name."""
    rest = name[len(ATTEMPT_PREFIX):] if name.startswith(ATTEMPT_PREFIX) else ""
    return int(rest) if rest.isdigit() else None


def attempt_names(names: Iterable[str]) -> list[str]:
    """The attempt<n> among ``names``, by n."""
    numbered = [(n, name) for name in names if (n := attempt_number(name)) is not None]
    return [name for _, name in sorted(numbered)]


# ---- what an attempt's channels and tables are called -----------------------------------

#: The DAQ's sensors (the channels' roles) and the SI units of their stored values.
ROLE_UNITS: Mapping[str, str] = {"force": "N", "lid": "m", "accel": "m/s^2"}

#: Phases, each of which names its datasets with its prefix <phase>_ (a second phase of
#: the same name in one attempt: <phase>2_ ...). The steps' phases come first, then the
#: engine's own, which are always stored raw.
PHASES: Mapping[str, str] = {
    "prepare": "a preparation at its drive",
    "settle": "a pull's settle before it starts",
    "pull": "a pull, and its deceleration to rest",
    "dwell": "a frequency response's dwell at each frequency",
    "wait": "a wait",
    "tare": "the tare: its settling windows and its own samples",
    "return": "the move back after a pull",
    "home": "homing the stage",
    "stop": "stopping the stage before an operator step",
    "after_operator": "the settle once the drive is back after an operator step",
    "after_resume": "the settle once the drive is back on a resume",
}

MIN_SUFFIX = "_min"  # a decimated channel's minima
MAX_SUFFIX = "_max"  # and maxima (the mean keeps the channel's own name)
TIME_SUFFIX = "_time"  # an irregular channel's timestamps
STATS_SUFFIX = "_stats"  # the stats policy's table
SNAPSHOTS_SUFFIX = "_snapshots"  # the snapshot policy's table of segments
FAULT_INFIX = "fault_"  # <prefix>fault_<role>: the block that tripped an interlock


class Kind:
    """Values of a channel's (or table's) ``kind`` attribute."""

    RAW = "raw"
    MEAN = "mean"
    MIN = "min"
    MAX = "max"
    SNAPSHOT = "snapshot"
    TIME = "time"
    FAULT_EVIDENCE = "fault evidence"
    TABLE = "table"


class Status:
    """Values of an attempt's ``status`` that readers rely on."""

    RUNNING = "running"
    DONE = "done"
    INTERRUPTED = "interrupted"
    FAILED = "failed: "  # followed by the fault kind


def phase_prefix(phase: str, n: int = 1) -> str:
    """The dataset prefix of the n-th phase named ``phase`` in an attempt."""
    return f"{phase}_" if n == 1 else f"{phase}{n}_"


def channel_name(prefix: str, role: str) -> str:
    """The channel of sensor ``role`` in the phase of ``prefix`` (e.g. pull_force)."""
    return f"{prefix}{role}"


def fault_channel(prefix: str, role: str) -> str:
    """The channel keeping the block that tripped an interlock, for a sensor the phase
    does not store raw (e.g. pull_fault_lid)."""
    return f"{prefix}{FAULT_INFIX}{role}"


PULL_FORCE = channel_name(phase_prefix("pull"), "force")
PULL_LID = channel_name(phase_prefix("pull"), "lid")
PREPARE_LID = channel_name(phase_prefix("prepare"), "lid")
PREPARE_LID_STATS = PREPARE_LID + STATS_SUFFIX
PULL_ACCEL_SNAPSHOTS = channel_name(phase_prefix("pull"), "accel") + SNAPSHOTS_SUFFIX
PREPARE_ACCEL_SNAPSHOTS = channel_name(phase_prefix("prepare"), "accel") + SNAPSHOTS_SUFFIX
INTERLOCK_ACCEL = "interlock_accel"
FREQUENCY_RESPONSE = "frequency_response"


def default_signal_rank(name: str, kind: str) -> int | None:
    """How well a channel of an attempt shows the run (0 best), None if not at all: the
    pull's force, then any other force, then the lid, each as stored raw or as means."""
    if kind not in (Kind.RAW, Kind.MEAN):
        return None
    if name == PULL_FORCE:
        return 0
    for rank, role in ((1, "force"), (2, "lid")):
        if name.endswith(f"_{role}") and FAULT_INFIX not in name:
            return rank
    return None


# ---- docs/run-file.md -------------------------------------------------------------------

BEGIN = ("<!-- BEGIN generated by `python -m rig.storage --write docs/run-file.md` "
         "from rig/storage/schema.py: edit it there -->")
END = "<!-- END generated -->"


def _para(text: str) -> list[str]:
    return [*textwrap.wrap(text, 88, break_on_hyphens=False, break_long_words=False), ""]


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _attr_rows(attrs: Iterable[Attr]) -> list[str]:
    return [f"| `@{a}` | {a.units or ''} | {_cell(a.meaning)}"
            f"{f' (NeXus: {a.nexus})' if a.nexus else ''} |" for a in attrs]


def markdown() -> str:
    """The layout section of docs/run-file.md."""
    out = [BEGIN, "", "## Layout", ""]
    out += _para("Every group has an `NX_class` attribute, and every dataset has a `units` "
                 "attribute (`\"\"` when it has none). Times are in seconds on the DAQ's "
                 "sample clock, counted from the start of the acquisition, unless the name "
                 "says `time` (ISO 8601, UTC). `<...>` is a name chosen at run time. A unit "
                 "run again after a resume gets a new `attempt<n>` group next to the "
                 "earlier ones; nothing already written is changed.")
    out += _para("Every name below is spelled once, in `rig/storage/schema.py` (the writer, "
                 "the readers and the tests use it). Names are never renamed: files "
                 "written by earlier versions open and report (the suite reads one, "
                 "`tests/data/format1-tiny.h5`). \"NeXus: NXc\" marks a name the NeXus "
                 "base class NXc defines; the others are sonorig's own.")
    out.append("```")
    for node in LAYOUT:
        if node.PATH.startswith("<") or "@" in node.PATH:
            continue
        depth = 0 if node.PATH == "/" else node.PATH.count("/")
        label = node.PATH if node.PATH == "/" else node.basename()
        if node.NX_CLASS and node.PATH != "/":
            label += "/"
        out.append(f"{'  ' * depth}{label:<{40 - 2 * depth}}{node.NX_CLASS or 'dataset'}")
    out += ["```", ""]
    for node in LAYOUT:
        kind = f" ({node.NX_CLASS})" if node.NX_CLASS else ""
        out += [f"### `{node.PATH}`{kind}", "", *_para(node.MEANING[0].upper()
                                                          + node.MEANING[1:] + ".")]
        names = node.all_names()
        attrs = [a for a in names if isinstance(a, Attr)]
        fields = [f for f in names if isinstance(f, Field)]
        if node is Summary:
            out += ["| key (`summary_<key>`) | units | meaning |", "|---|---|---|"]
            out += [f"| `{a}` | {a.units} | {_cell(a.meaning)} |" for a in attrs]
            out.append("")
            continue
        if attrs:
            out += ["| attribute | units | meaning |", "|---|---|---|", *_attr_rows(attrs),
                    ""]
        if fields:
            out += ["| dataset | units | type | meaning |", "|---|---|---|---|"]
            out += [f"| `{f}` | {f.units} | {f.dtype} | {_cell(f.meaning)}"
                    f"{f' (NeXus: {f.nexus})' if f.nexus else ''} |" for f in fields]
            out.append("")
    out += ["### Names of channels and tables", ""]
    out += _para(
        "A phase of a step names its datasets `<phase>_<role>` (a second phase of the same "
        "name in one attempt: `<phase>2_<role>` ...), the roles and their units being "
        + ", ".join(f"`{r}` ({u})" for r, u in ROLE_UNITS.items()) + ". A decimated "
        f"channel adds `<channel>{MIN_SUFFIX}` and `<channel>{MAX_SUFFIX}`; an irregular "
        f"one `<channel>{TIME_SUFFIX}`; the stats policy stores the table "
        f"`<channel>{STATS_SUFFIX}`, the snapshot policy `<channel>{SNAPSHOTS_SUFFIX}`; a "
        "block that tripped an interlock on a sensor the phase does not store raw is kept "
        f"as `<phase>_{FAULT_INFIX}<role>` (`kind=\"{Kind.FAULT_EVIDENCE}\"`).")
    out += ["| phase | what |", "|---|---|"]
    out += [f"| `{p}` | {_cell(m)} |" for p, m in PHASES.items()]
    out.append("")
    out += _para("The readers rely on " + ", ".join(
        f"`{n}`" for n in (PULL_FORCE, PULL_LID, PREPARE_LID, PREPARE_LID_STATS,
                           PULL_ACCEL_SNAPSHOTS, PREPARE_ACCEL_SNAPSHOTS, INTERLOCK_ACCEL,
                           FREQUENCY_RESPONSE)) + ".")
    out.append(END)
    return "\n".join(out) + "\n"


def splice(doc: str) -> str:
    """``doc`` with its generated section (from the line that starts like BEGIN to the
    END line) replaced by `markdown()`."""
    mark = BEGIN.split(" by ", 1)[0]
    start = doc.find(mark)
    end = doc.find(END + "\n", start)
    if start < 0 or end < 0:
        raise StorageError(f"the document has no generated section ({mark} ... {END})")
    return doc[:start] + markdown() + doc[end + len(END) + 1:]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m rig.storage",
                                 description="the run file's layout, as docs/run-file.md "
                                 "shows it")
    ap.add_argument("--markdown", action="store_true", help="print the layout section")
    ap.add_argument("--write", metavar="DOC", type=Path,
                    help="replace the generated section of DOC")
    ap.add_argument("--check", metavar="DOC", type=Path,
                    help="exit 1 when DOC's generated section is not up to date")
    args = ap.parse_args(argv)
    try:
        if args.write:
            text = args.write.read_text(encoding="utf-8")
            args.write.write_text(splice(text), encoding="utf-8")
        if args.check:
            text = args.check.read_text(encoding="utf-8")
            fresh = splice(text)
    except (OSError, StorageError) as exc:
        print(f"python -m rig.storage: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if fresh != text:
            print(f"{args.check}: its layout section is not what rig/storage/schema.py "
                  "says: run python -m rig.storage --write " + str(args.check),
                  file=sys.stderr)
            return 1
    if args.markdown or not (args.write or args.check):
        sys.stdout.write(markdown())
    return 0


