"""The daemon's durable state: the job queue, its history and the daemon's log, in one
SQLite database in the state directory (WAL journal, so readers never block the worker).

Job statuses: ``queued`` (waits its turn), ``running``, ``waiting`` (interrupted run
that waits for ``rig continue``), ``done``, ``faulted``, ``aborted``, ``cancelled``.
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ACTIVE = ("queued", "running", "waiting")
FINISHED = ("done", "faulted", "aborted", "cancelled")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    protocol TEXT NOT NULL,
    name TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    options TEXT NOT NULL DEFAULT '{}',
    status TEXT NOT NULL,
    resume INTEGER NOT NULL DEFAULT 0,
    submitted REAL NOT NULL,
    started REAL,
    ended REAL,
    run_file TEXT,
    reason TEXT NOT NULL DEFAULT '',
    exit_code INTEGER,
    counts TEXT NOT NULL DEFAULT '{}',
    units_total INTEGER NOT NULL DEFAULT 0,
    estimated_s REAL NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS log (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    wall REAL NOT NULL,
    job INTEGER,
    kind TEXT NOT NULL,
    message TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS settings (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


class StateDB:
    """Thread-safe access to ``<state-dir>/daemon.sqlite``; every write is committed."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._lock = threading.RLock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")  # a job's status survives a power cut
        self._db.executescript(_SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    # ---- jobs ----------------------------------------------------------------------
    def submit(self, protocol: str, name: str, sha256: str, options: dict[str, Any], *,
               units_total: int = 0, estimated_s: float = 0.0) -> dict[str, Any]:
        with self._tx() as db:
            cur = db.execute(
                "INSERT INTO jobs (protocol, name, sha256, options, status, submitted, "
                "units_total, estimated_s) VALUES (?, ?, ?, ?, 'queued', ?, ?, ?)",
                (protocol, name, sha256, json.dumps(options), time.time(), units_total,
                 estimated_s))
            job_id = int(cur.lastrowid or 0)
        return self.job(job_id) or {}

    def job(self, job_id: int) -> dict[str, Any] | None:
        with self._lock:
            row = self._db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _job(row) if row else None

    def jobs(self, statuses: tuple[str, ...] | None = None, limit: int = 200
             ) -> list[dict[str, Any]]:
        with self._lock:
            if statuses is None:
                rows = self._db.execute("SELECT * FROM jobs ORDER BY id DESC LIMIT ?",
                                        (limit,)).fetchall()
            else:
                marks = ",".join("?" * len(statuses))
                rows = self._db.execute(
                    f"SELECT * FROM jobs WHERE status IN ({marks}) ORDER BY resume DESC, id",
                    statuses).fetchall()
        return [_job(r) for r in rows]

    def next_queued(self) -> dict[str, Any] | None:
        """The next job to run: an interrupted run to resume first, then by submission."""
        with self._lock:
            row = self._db.execute("SELECT * FROM jobs WHERE status = 'queued' "
                                   "ORDER BY resume DESC, id LIMIT 1").fetchone()
        return _job(row) if row else None

    def update(self, job_id: int, **fields: Any) -> None:
        if not fields:
            return
        for key in ("counts", "options"):
            if key in fields and not isinstance(fields[key], str):
                fields[key] = json.dumps(fields[key])
        cols = ", ".join(f"{k} = ?" for k in fields)
        with self._tx() as db:
            db.execute(f"UPDATE jobs SET {cols} WHERE id = ?", (*fields.values(), job_id))

    def transition(self, job_id: int, old: tuple[str, ...], **fields: Any) -> bool:
        """Update only if the job's status is one of ``old`` (atomic); True if it was."""
        cols = ", ".join(f"{k} = ?" for k in fields)
        marks = ",".join("?" * len(old))
        with self._tx() as db:
            cur = db.execute(f"UPDATE jobs SET {cols} WHERE id = ? AND status IN ({marks})",
                             (*fields.values(), job_id, *old))
            return cur.rowcount == 1

    # ---- log -----------------------------------------------------------------------
    def log(self, kind: str, message: str, job: int | None = None) -> int:
        with self._tx() as db:
            cur = db.execute("INSERT INTO log (wall, job, kind, message) VALUES (?, ?, ?, ?)",
                             (time.time(), job, kind, message))
            return int(cur.lastrowid or 0)

    def logs(self, after: int = 0, limit: int = 500) -> list[dict[str, Any]]:
        with self._lock:
            if after <= 0:  # the newest ``limit``, oldest first
                rows = self._db.execute("SELECT * FROM (SELECT * FROM log ORDER BY id DESC "
                                        "LIMIT ?) ORDER BY id", (limit,)).fetchall()
            else:
                rows = self._db.execute("SELECT * FROM log WHERE id > ? ORDER BY id LIMIT ?",
                                        (after, limit)).fetchall()
        return [dict(r) for r in rows]

    # ---- settings ------------------------------------------------------------------
    def setting(self, key: str, default: str | None = None) -> str | None:
        with self._lock:
            row = self._db.execute("SELECT value FROM settings WHERE key = ?",
                                   (key,)).fetchone()
        return row["value"] if row else default

    def set_setting(self, key: str, value: str) -> None:
        with self._tx() as db:
            db.execute("INSERT INTO settings (key, value) VALUES (?, ?) ON CONFLICT(key) "
                       "DO UPDATE SET value = excluded.value", (key, value))


def _job(row: sqlite3.Row) -> dict[str, Any]:
    out = dict(row)
    out["options"] = json.loads(out.get("options") or "{}")
    out["counts"] = json.loads(out.get("counts") or "{}")
    out["resume"] = bool(out.get("resume"))
    return out
