"""The run's progress journal: JSON lines beside the run file, each record fsynced.

The journal, not the HDF5 file, is what `rig resume` trusts for "which units are done":
one small append + fsync per record cannot be half-applied, and a line torn by a crash
(the last one, without its newline or not valid JSON) is ignored on reading. A garbled
line anywhere else is damage (`JournalDamaged`, with file:line); an append that finds
no room takes its half-written line back and raises DiskFull.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rig.errors import DamagedFile, DiskFull, StorageError
from rig.storage import diskfull

#: record "event" values that mean a unit needs no more work
FINISHED = frozenset({"unit_done", "unit_skipped"})
#: the journal of RUN.h5 is RUN.journal.jsonl
JOURNAL_SUFFIX = ".journal.jsonl"
#: the record that starts a run: it names the run (``run_id``, ``run_file``)
RUN_STARTED = "run_started"


def journal_path(run_file: str | os.PathLike[str]) -> Path:
    """The journal beside a run file: ``RUN.h5`` -> ``RUN.journal.jsonl``."""
    p = Path(run_file)
    return p.with_name(p.stem + JOURNAL_SUFFIX)


class JournalDamaged(DamagedFile, ValueError):
    """A journal line that is not the last is not a JSON object (or the journal belongs
    to another run). Also a ValueError, as the journal raised before."""


class Journal:
    """Append-only JSON-lines journal; `append` returns once the record is on disk."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._truncate_torn_tail()

    def _truncate_torn_tail(self) -> None:
        # A torn last line would otherwise glue itself to the next record, and a garbled
        # one (a crash mid-write) would become a garbled line in the middle. A whole
        # record that only lacks its newline is kept: it was written, not torn.
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        if not data:
            return
        whole = data.endswith(b"\n")
        cut = data[:-1].rfind(b"\n") + 1 if whole else data.rfind(b"\n") + 1
        tail = data[cut:].strip()
        if whole and (not tail or _is_record(tail)):
            return
        try:
            with open(self.path, "r+b") as fh:
                if not whole and _is_record(tail):
                    fh.seek(0, os.SEEK_END)
                    fh.write(b"\n")
                else:
                    fh.truncate(cut)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            raise self._error(exc, "repairing the last line of") from exc

    def append(self, record: Mapping[str, Any]) -> None:
        """Write one record (a JSON object, one line) and fsync it; DiskFull when there
        is no room (nothing of the record is left in the journal then)."""
        line = json.dumps(dict(record), separators=(",", ":"), sort_keys=True, default=str)
        data = line.encode() + b"\n"
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        except OSError as exc:
            raise self._error(exc, "opening") from exc
        try:
            start = os.lseek(fd, 0, os.SEEK_END)
            try:
                view = memoryview(data)
                while view:  # a short write is continued, not left torn
                    view = view[os.write(fd, view):]
                os.fsync(fd)
            except OSError as exc:
                self._take_back(fd, start)
                raise self._error(exc, "appending to") from exc
        finally:
            os.close(fd)

    @staticmethod
    def _take_back(fd: int, start: int) -> None:
        # shrinking needs no space: the journal ends with its last whole record again
        try:
            if os.fstat(fd).st_size > start:
                os.ftruncate(fd, start)
                os.fsync(fd)
        except OSError:
            pass  # the torn tail is then cut when the journal is next opened

    def _error(self, exc: OSError, verb: str) -> StorageError:
        if diskfull.is_disk_full(exc):
            free = diskfull.free_bytes(self.path.parent)
            return DiskFull(f"{self.path}: {verb} the journal failed: {diskfull.cause(exc)}; "
                            f"{diskfull.human(free)} free on {self.path.parent}. Free "
                            f"space, then `rig resume {self.path}`")
        return StorageError(f"{self.path}: {verb} the journal failed: {exc}")

    def records(self) -> list[dict[str, Any]]:
        """Every complete record, in order; a torn or garbled last line is skipped, any
        other line that is not a JSON object raises JournalDamaged naming file:line."""
        if not self.path.exists():
            return []
        out: list[dict[str, Any]] = []
        try:
            lines = self.path.read_bytes().split(b"\n")
        except OSError as exc:
            raise StorageError(f"{self.path}: cannot read the journal: {exc}") from exc
        last = max((i for i, raw in enumerate(lines) if raw.strip()), default=-1)
        for i, raw in enumerate(lines):
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw)
            except ValueError as exc:
                if i == last:  # the last record, torn or garbled by a crash mid-write
                    continue
                raise JournalDamaged(
                    f"{self.path}:{i + 1}: garbled journal line ({exc}): "
                    f"{_shown(raw)}; the records after it cannot be trusted. Repair or "
                    "remove the line (keep a copy), then try again") from exc
            if not isinstance(rec, dict):
                if i == last:
                    continue
                raise JournalDamaged(f"{self.path}:{i + 1}: a journal line is not a JSON "
                                     f"object: {_shown(raw)}")
            out.append(rec)
        return out

    def done(self) -> set[str]:
        """Ids of units finished (done or skipped): records {"event": "unit_done"|
        "unit_skipped", "unit": id}."""
        return {str(r["unit"]) for r in self.records()
                if r.get("event") in FINISHED and "unit" in r}

    def run_id(self) -> str | None:
        """The run this journal belongs to, from its first run_started record: its
        ``run_id``, else the stem of its ``run_file`` (the run id at creation)."""
        for r in self.records():
            if r.get("event") == RUN_STARTED:
                if r.get("run_id"):
                    return str(r["run_id"])
                if r.get("run_file"):
                    return Path(str(r["run_file"])).stem
                return None
        return None

    def check_run(self, run_file: str | os.PathLike[str]) -> str:
        """The run id shared by this journal and ``run_file`` (its /entry run_id); raises
        JournalDamaged "journal of another run" when they differ, and when the journal
        has no run_started record naming its run; StorageError/DamagedFile when the run
        file cannot be read."""
        from rig.storage.reader import open_run
        from rig.storage.schema import Entry

        mine = self.run_id()
        if mine is None:
            raise JournalDamaged(f"{self.path}: the journal names no run (no {RUN_STARTED} "
                                 "record with run_id or run_file): it cannot be matched to "
                                 f"{run_file}")
        with open_run(run_file) as f:
            try:
                theirs = f[Entry.PATH].attrs[Entry.RUN_ID]
            except (KeyError, OSError, RuntimeError) as exc:
                raise DamagedFile(f"{run_file}: no {Entry.PATH} {Entry.RUN_ID} to match the "
                                  f"journal {self.path} against ({exc})") from exc
        theirs = theirs.decode() if isinstance(theirs, bytes) else str(theirs)
        if theirs != mine:
            raise JournalDamaged(f"{self.path}: journal of another run: it belongs to run "
                                 f"{mine!r}, {run_file} is run {theirs!r}. Put each journal "
                                 "beside its own run file")
        return mine


def _is_record(raw: bytes) -> bool:
    try:
        return isinstance(json.loads(raw), dict)
    except ValueError:
        return False


def _shown(raw: bytes) -> str:
    text = raw.decode("utf-8", "replace")
    return repr(text if len(text) <= 80 else text[:77] + "...")
