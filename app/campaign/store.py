"""A campaign's results on disk: one SQLite row per finished run, written as each run ends.

    runs(key PRIMARY KEY, job, status 'done'|'failed', attempts, reason, figures JSON, result BLOB, wall_s, finished_at)

Each row is one transaction, so a crash (of a worker, of the parent, of the machine) loses at most the runs still
going; `--resume` skips every key already here. `result` is the job function's return value, pickled, so a
resumed evaluation reads back exactly what it would have computed; `figures` is its flat JSON view for queries
and reports.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import pickle
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY, job TEXT NOT NULL, status TEXT NOT NULL, attempts INTEGER NOT NULL, reason TEXT,
    figures TEXT, result BLOB, wall_s REAL, finished_at REAL)"""


class StoreError(ValueError):
    """A results file that cannot be used: one line naming it."""


@dataclass(frozen=True)
class StoredRun:
    """One finished run as the store holds it."""

    key: str
    job: str
    status: str  # "done" (the job function returned) or "failed" (it raised, or its worker died twice)
    attempts: int
    reason: str | None
    figures: dict
    result: Any
    wall_s: float


class ResultStore:
    """The SQLite file of a campaign's finished runs."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            if not path.exists():
                _create(path)
            self._db = sqlite3.connect(path, timeout=60.0)
            _prepare(self._db)
        except (OSError, sqlite3.DatabaseError) as err:
            raise StoreError(f"{path}: cannot use as a results database ({err})") from None

    def record(self, key: str, job: object, status: str, attempts: int, reason: str | None, result: Any,
               wall_s: float) -> None:
        """One finished run, in one transaction."""
        row = (key, repr(job), status, attempts, reason, json.dumps(flat_figures(result)),
               pickle.dumps(result) if status == "done" else None, wall_s, time.time())
        with self._db:
            self._db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", row)

    def finished(self) -> dict[str, StoredRun]:
        """Every run recorded so far, by key."""
        try:
            rows = self._db.execute("SELECT key, job, status, attempts, reason, figures, result, wall_s FROM runs")
            return {r[0]: StoredRun(r[0], r[1], r[2], r[3], r[4], json.loads(r[5] or "{}"),
                                    pickle.loads(r[6]) if r[6] is not None else None, r[7] or 0.0) for r in rows}
        except (sqlite3.DatabaseError, pickle.UnpicklingError, json.JSONDecodeError) as err:
            raise StoreError(f"{self.path}: unreadable results database ({err})") from None

    def close(self) -> None:
        self._db.close()


def _create(path: Path) -> None:
    """A new results file, made whole under another name and then moved into place: a reader polling `path` (a
    report, a test waiting for rows) finds no file or a file with its table, never the empty database that
    sqlite makes on connecting."""
    part = path.with_name(path.name + ".new")
    part.unlink(missing_ok=True)
    with contextlib.closing(sqlite3.connect(part)) as db:
        _prepare(db)
    os.replace(part, path)


def _prepare(db: sqlite3.Connection) -> None:
    """The results table in WAL mode (a reader, the report, never blocks the writer); a file that has them is kept."""
    db.execute("PRAGMA journal_mode=WAL")
    db.execute(SCHEMA)
    db.commit()


def resumable_store(path: Path, resume: bool) -> ResultStore:
    """The store a resumable command keeps its runs in: the one left at `path` with `resume`, else a fresh one."""
    if path.exists() and not resume:
        path.unlink()
    return ResultStore(path)


def flat_figures(result: Any) -> dict:
    """The scalar fields of a result (a dict or a dataclass's fields), JSON-safe: what reports query."""
    items = result.items() if isinstance(result, dict) else getattr(result, "__dict__", {}).items()
    out = {}
    for k, v in items:
        if isinstance(v, bool | str) or v is None:
            out[k] = v
        elif isinstance(v, int | float) or hasattr(v, "item") and getattr(v, "ndim", 1) == 0:
            f = float(v)
            out[k] = f if math.isfinite(f) else None
    return out
