"""Run files (HDF5, NeXus-style, crash safe) and the progress journal beside them."""

from rig.storage.journal import Journal
from rig.storage.reader import open_run
from rig.storage.runfile import (
    COMPRESSION,
    ChannelWriter,
    RunFile,
    RunMeta,
    StorageError,
    TableWriter,
    UnitWriter,
)

__all__ = ["COMPRESSION", "ChannelWriter", "Journal", "RunFile", "RunMeta", "StorageError",
           "TableWriter", "UnitWriter", "open_run"]
