"""A run file from `rig run --sim` opens in a generic HDF5 tool, not only in h5py."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from enginekit import protocol, run

from rig.storage.schema import NX_CLASS, PULL_FORCE, UNITS, Entry, attempt_path

H5DUMP = shutil.which("h5dump")


@pytest.mark.skipif(H5DUMP is None, reason="h5dump (Debian hdf5-tools) is not installed; "
                                            ".ci/run installs it")
def test_h5dump_reads_the_header_the_data_and_the_units(tmp_path):
    res = run(protocol(tmp_path))
    path = str(res.paths.run_file)
    header = subprocess.run([H5DUMP, "-H", path], capture_output=True, text=True, timeout=60)
    assert header.returncode == 0, header.stderr
    entry = Entry.basename()
    assert f'GROUP "{entry}"' in header.stdout and f'ATTRIBUTE "{NX_CLASS}"' in header.stdout
    force = f"{attempt_path('u0002-s1-vib0pct-v1000ums-r1', 1)}/{PULL_FORCE}"
    data = subprocess.run([H5DUMP, "-d", force, "-c", "3", "-a", f"{force}/{UNITS}", path],
                          capture_output=True, text=True, timeout=60)
    assert data.returncode == 0, data.stderr
    assert "H5T_IEEE_F64LE" in data.stdout and '"N"' in data.stdout
