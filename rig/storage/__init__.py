"""Run files (HDF5, NeXus-style, crash safe) and the progress journal beside them."""

from rig.storage.journal import JOURNAL_SUFFIX, Journal, JournalDamaged, journal_path
from rig.storage.lock import RunLock, lock_path, reserve_run_paths
from rig.storage.reader import FileState, file_state, open_run, units_done
from rig.storage.runfile import (
    COMPRESSION,
    ChannelWriter,
    RunFile,
    RunMeta,
    StorageError,
    TableWriter,
    UnitWriter,
)
from rig.storage.space import SpaceCheck, check_space

__all__ = ["COMPRESSION", "JOURNAL_SUFFIX", "ChannelWriter", "FileState", "Journal",
           "JournalDamaged", "RunFile", "RunLock", "RunMeta", "SpaceCheck", "StorageError",
           "TableWriter", "UnitWriter", "check_space", "file_state", "journal_path",
           "lock_path", "open_run", "reserve_run_paths", "units_done"]
