"""Recovery of a run file whose writer died: clear the superblock's open-for-write flags.

A writer killed in SWMR mode leaves the superblock (format version 2 or 3) marked as
"open for write", and HDF5 then refuses to open the file for writing again (only SWMR
readers are let in). `h5clear -s --increment` is the library's tool for this; it is not
always installed and h5py does not expose it, so the same two edits are done here: the
status flags are cleared and the end-of-allocation address is moved to the end of the
file when the file is longer, so that space the dead writer used past its last flush is
never handed out again while a stale pointer could still reach it. The superblock
checksum (Jenkins lookup3) is checked against the stored one first, so that a file of
another layout is never touched, and recomputed.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path

from rig.errors import DamagedFile

SIGNATURE = b"\x89HDF\r\n\x1a\n"
_MASK = 0xFFFFFFFF
#: status flag bits (HDF5 file format, superblock versions 2 and 3)
WRITE_ACCESS = 0x1
SWMR_WRITE_ACCESS = 0x4


class SuperblockError(DamagedFile):
    """The run file's superblock is not the HDF5 layout this module can repair: not an
    HDF5 file, another layout, or its first bytes are damaged."""


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _MASK


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 `hashlittle`, the checksum of HDF5 metadata."""
    length = len(data)
    a = b = c = (0xDEADBEEF + length + initval) & _MASK
    i = 0
    while length - i > 12:
        x, y, z = struct.unpack_from("<III", data, i)
        a, b, c = (a + x) & _MASK, (b + y) & _MASK, (c + z) & _MASK
        a = (a - c) & _MASK; a ^= _rot(c, 4); c = (c + b) & _MASK  # noqa: E702
        b = (b - a) & _MASK; b ^= _rot(a, 6); a = (a + c) & _MASK  # noqa: E702
        c = (c - b) & _MASK; c ^= _rot(b, 8); b = (b + a) & _MASK  # noqa: E702
        a = (a - c) & _MASK; a ^= _rot(c, 16); c = (c + b) & _MASK  # noqa: E702
        b = (b - a) & _MASK; b ^= _rot(a, 19); a = (a + c) & _MASK  # noqa: E702
        c = (c - b) & _MASK; c ^= _rot(b, 4); b = (b + a) & _MASK  # noqa: E702
        i += 12
    tail = data[i:]
    if not tail:
        return c
    x, y, z = struct.unpack("<III", tail.ljust(12, b"\0"))
    a, b, c = (a + x) & _MASK, (b + y) & _MASK, (c + z) & _MASK
    c ^= b; c = (c - _rot(b, 14)) & _MASK  # noqa: E702
    a ^= c; a = (a - _rot(c, 11)) & _MASK  # noqa: E702
    b ^= a; b = (b - _rot(a, 25)) & _MASK  # noqa: E702
    c ^= b; c = (c - _rot(b, 16)) & _MASK  # noqa: E702
    a ^= c; a = (a - _rot(c, 4)) & _MASK  # noqa: E702
    b ^= a; b = (b - _rot(a, 14)) & _MASK  # noqa: E702
    c ^= b; c = (c - _rot(b, 24)) & _MASK  # noqa: E702
    return c


def _read(path: Path) -> tuple[bytearray, int]:
    with open(path, "rb") as fh:
        head = bytearray(fh.read(12))
        if head[:8] != SIGNATURE:
            raise SuperblockError(f"{path}: not an HDF5 file (its first bytes are not the "
                                  "HDF5 signature): is it a run file, or is its start "
                                  "damaged?")
        if len(head) < 12 or head[8] not in (2, 3):
            raise SuperblockError(f"{path}: an HDF5 file without the version 2/3 "
                                  "superblock rig.storage writes (was it written by "
                                  "rig.storage?)")
        size_o = head[9]
        n = 12 + 4 * size_o
        fh.seek(0)
        block = bytearray(fh.read(n + 4))
    if size_o not in (4, 8) or len(block) < n + 4:
        raise SuperblockError(f"{path}: the HDF5 superblock is cut short or damaged "
                              "(its first bytes)")
    (stored,) = struct.unpack_from("<I", block, n)
    if lookup3(bytes(block[:n])) != stored:
        raise SuperblockError(f"{path}: superblock checksum mismatch (its first "
                              f"{n + 4} bytes are damaged, or it is another layout)")
    return block, size_o


@dataclass(frozen=True)
class Superblock:
    """What a version 2/3 superblock says about its file."""

    version: int
    flags: int  # 0 after a clean close; WRITE_ACCESS, SWMR_WRITE_ACCESS while written
    base_addr: int
    eof_addr: int  # the end-of-file address HDF5 recorded: the file's size, or more

    @property
    def open_for_write(self) -> bool:
        return bool(self.flags & WRITE_ACCESS)

    @property
    def swmr(self) -> bool:
        return bool(self.flags & SWMR_WRITE_ACCESS)


def read_superblock(path: str | os.PathLike[str]) -> Superblock:
    """The superblock of the file at ``path`` (checksum verified)."""
    block, size_o = _read(Path(path))
    fmt = "<Q" if size_o == 8 else "<I"
    (base,) = struct.unpack_from(fmt, block, 12)
    (eof,) = struct.unpack_from(fmt, block, 12 + 2 * size_o)
    return Superblock(version=block[8], flags=block[11], base_addr=base, eof_addr=eof)


def status_flags(path: str | os.PathLike[str]) -> int:
    """The superblock's file-consistency flags (0 after a clean close)."""
    block, _ = _read(Path(path))
    return block[11]


def clear_status(path: str | os.PathLike[str]) -> bool:
    """Clear the open-for-write flags of a file whose writer died; True if it changed.

    Only call this when no process has the file open for writing.
    """
    p = Path(path)
    block, size_o = _read(p)
    if block[11] == 0:
        return False
    fmt = "<Q" if size_o == 8 else "<I"
    eoa_at = 12 + 2 * size_o
    (eoa,) = struct.unpack_from(fmt, block, eoa_at)
    eof = p.stat().st_size
    # like h5clear --increment: past both the recorded EOA and whatever was written
    new_eoa = max(eoa, eof)
    block[11] = 0
    struct.pack_into(fmt, block, eoa_at, new_eoa)
    n = 12 + 4 * size_o
    struct.pack_into("<I", block, n, lookup3(bytes(block[:n])))
    with open(p, "r+b") as fh:
        if new_eoa > eof:  # HDF5 refuses a file shorter than its EOA ("truncated")
            fh.truncate(new_eoa)
        fh.write(block)
        fh.flush()
        os.fsync(fh.fileno())
    return True
