"""Free space before a run: is there room for what the plan will write?

The plan's data estimate (`rig validate` prints it) counts raw bytes, before
compression: deflate stores force records in about a quarter of that, accelerometer
noise in nearly all of it, so the estimate is an upper bound. A run is refused when the
free space (or the process's file-size limit) is below `REFUSE_BELOW` times it, and a
warning is given below `WARN_BELOW` times: other runs, the journal and the report share
the disk, and a full disk ends a run early (`DiskFull`, then `rig resume`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from rig.storage.diskfull import free_bytes, human, size_limit

#: refuse to start when free space < REFUSE_BELOW x the estimate
REFUSE_BELOW = 1.2
#: warn when free space < WARN_BELOW x the estimate
WARN_BELOW = 3.0

Verdict = Literal["ok", "warn", "refuse"]


@dataclass(frozen=True)
class SpaceCheck:
    """The verdict and the figures behind it; ``message`` says them for a person."""

    verdict: Verdict
    free_bytes: int | None  # None: the file system would not say
    estimate_bytes: float
    limited_by: str  # what the free figure is: the file system's space, or ulimit -f
    message: str

    @property
    def margin(self) -> float:
        """Free space over the estimate (inf for an empty plan or unknown space)."""
        if self.free_bytes is None or self.estimate_bytes <= 0:
            return float("inf")
        return self.free_bytes / self.estimate_bytes


def check_space(directory: str | os.PathLike[str], estimate_bytes: float) -> SpaceCheck:
    """Compare the free space where the run will be written (``directory``, or its
    nearest existing parent when it does not exist yet) with the plan's estimate."""
    where = Path(directory)
    free = free_bytes(where)
    limited_by = f"free on the file system of {where}"
    limit = size_limit()
    if limit is not None and (free is None or limit < free):
        free, limited_by = limit, "allowed per file by this process's limit (ulimit -f)"
    need = max(0.0, float(estimate_bytes))
    if free is None:
        return SpaceCheck("warn", None, need, limited_by,
                          f"{where}: the free space cannot be read; the run writes up to "
                          f"{human(need)} (uncompressed estimate)")
    margin = free / need if need > 0 else float("inf")
    head = (f"{where}: {human(free)} {limited_by}, the plan writes up to {human(need)} "
            f"(uncompressed estimate)")
    if margin < REFUSE_BELOW:
        short = REFUSE_BELOW * need - free
        return SpaceCheck("refuse", free, need, limited_by,
                          f"{head}: margin {margin:.2f}x, below the {REFUSE_BELOW:g}x a run "
                          f"needs. Free at least {human(short)}, or choose another --out")
    if margin < WARN_BELOW:
        return SpaceCheck("warn", free, need, limited_by,
                          f"{head}: margin {margin:.2f}x, below {WARN_BELOW:g}x; the run "
                          "may stop on a full disk (it can then be resumed)")
    shown = "unlimited" if margin == float("inf") else f"{margin:.3g}x"
    return SpaceCheck("ok", free, need, limited_by, f"{head}: margin {shown}")
