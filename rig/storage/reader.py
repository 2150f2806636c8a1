"""Open a run file for reading, whatever state its writer left it in.

A run being written is read in SWMR mode; a cleanly closed one plainly; one whose writer
was killed inside a structure window (between SWMR phases) carries an "open for write"
flag that HDF5 refuses: it is read from a copy whose flag is cleared, so a reader never
changes the file a writer (or ``rig resume``) may still own.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import h5py

from rig.storage.runfile import StorageError
from rig.storage.superblock import clear_status


@contextlib.contextmanager
def open_run(path: str | os.PathLike[str]) -> Iterator[h5py.File]:
    """The run file at ``path`` as an open read-only h5py.File."""
    p = Path(path)
    if not p.exists():
        raise StorageError(f"{p}: no such run file")
    for swmr in (True, False):
        try:
            f = h5py.File(p, "r", swmr=swmr, locking=False)
        except OSError:
            continue
        with f:
            yield f
        return
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / p.name
        shutil.copyfile(p, copy)
        clear_status(copy)
        try:
            f = h5py.File(copy, "r", locking=False)
        except OSError as exc:
            raise StorageError(f"{p}: cannot be read even after clearing its writer's "
                               f"flags: {exc}") from exc
        with f:
            yield f
