"""The run's progress journal: JSON lines beside the run file, each record fsynced.

The journal, not the HDF5 file, is what `rig resume` trusts for "which units are done":
one small append + fsync per record cannot be half-applied, and a line torn by a crash
(the last one, without its newline or not valid JSON) is ignored on reading.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: record "event" values that mean a unit needs no more work
FINISHED = frozenset({"unit_done", "unit_skipped"})


class Journal:
    """Append-only JSON-lines journal; `append` returns once the record is on disk."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._truncate_torn_tail()

    def _truncate_torn_tail(self) -> None:
        # a torn last line would otherwise glue itself to the next record
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as fh:
                fh.truncate(keep)
                os.fsync(fh.fileno())

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one record (a JSON object, one line) and fsync it."""
        line = json.dumps(dict(record), separators=(",", ":"), sort_keys=True, default=str)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode() + b"\n")
            os.fsync(fd)
        finally:
            os.close(fd)

    def records(self) -> list[dict[str, Any]]:
        """Every complete record, in order; a torn or garbled last line is skipped."""
        if not self.path.exists():
            return []
        out: list[dict[str, Any]] = []
        lines = self.path.read_bytes().split(b"\n")
        for i, raw in enumerate(lines):
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw)
            except ValueError:
                if i >= len(lines) - 2:  # only the last line may be torn by a crash
                    continue
                raise
            if isinstance(rec, dict):
                out.append(rec)
        return out

    def done(self) -> set[str]:
        """Ids of units finished (done or skipped): records {"event": "unit_done"|
        "unit_skipped", "unit": id}."""
        return {str(r["unit"]) for r in self.records()
                if r.get("event") in FINISHED and "unit" in r}
