"""The result store of a sweep: one DuckDB database of run records, the per-step logs as Parquet.

Layout of a store folder::

    STORE/store.duckdb        tables runs (one row per run, keyed by its RunSpec key), sweeps
                              (one row per finished sweep) and meta (the schema version)
    STORE/logs/KEY.parquet    each run's per-step log

What it guarantees:

- **A record is whole or absent.** A run's log is written to a temporary file, flushed to
  disk and renamed into ``logs/``; only then is its row inserted, in one transaction that
  also holds the log's SHA-256. A process killed at any moment leaves at most an orphan log
  file without a row (ignored, and replaced when the run is redone), never a row without its
  log or a half-written one.
- **No duplicates.** The key is the primary key; a run already stored is skipped, once its
  log is checked: a run whose log is missing or not the one recorded is run again and its
  record replaced (:meth:`ResultStore.lost_keys`).
- **No misreading.** The store records its schema version. A store of an older version with
  a migration (:data:`MIGRATIONS`) is migrated when opened for writing, one transaction per
  step; any other version is refused with a message saying so. A log whose digest or run id
  disagrees with its row is refused.
- **Its history.** Each finished sweep adds a row to ``sweeps``: what it planned, skipped and
  ran, its wall time, executor, workers and machine.
- **One writer.** DuckDB locks the database file; a second process writing the same store
  gets a clear error instead of a corrupt file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from vlm_case import __version__
from vlm_case.experiments.runs import RunRecord
from vlm_case.loop.log_schema import RunLog
from vlm_case.validation import ConfigError

STORE_SCHEMA_VERSION = 2
"""Version of the store's layout and tables (2 added the ``sweeps`` table)."""

_SWEEP_COLUMNS = (
    "started_at TIMESTAMP NOT NULL, finished_at TIMESTAMP NOT NULL, planned INTEGER NOT NULL, "
    "skipped INTEGER NOT NULL, executed INTEGER NOT NULL, errors INTEGER NOT NULL, "
    "wall_s DOUBLE NOT NULL, run_wall_s DOUBLE NOT NULL, executor VARCHAR NOT NULL, "
    "workers INTEGER NOT NULL, machine VARCHAR NOT NULL, vlm_case_version VARCHAR NOT NULL"
)


def _migrate_1_to_2(database: Any) -> None:
    """Version 1 had no sweep history: add the empty ``sweeps`` table."""
    database.execute(f"CREATE TABLE sweeps ({_SWEEP_COLUMNS})")


MIGRATIONS: dict[int, Any] = {1: _migrate_1_to_2}
"""Schema version -> the step that brings a store of that version to the next."""

DB_FILE = "store.duckdb"
LOGS_DIR = "logs"

_COLUMNS = (
    ("key", "VARCHAR PRIMARY KEY"),
    ("scenario_id", "VARCHAR NOT NULL"),
    ("scenario_group", "VARCHAR NOT NULL"),
    ("condition", "VARCHAR NOT NULL"),
    ("town", "VARCHAR NOT NULL"),
    ("swept_speed_kph", "DOUBLE NOT NULL"),
    ("controller", "VARCHAR NOT NULL"),
    ("solver", "VARCHAR"),
    ("context_backend", "VARCHAR NOT NULL"),
    ("seed", "BIGINT NOT NULL"),
    ("outcome", "VARCHAR NOT NULL"),
    ("paper_outcome", "VARCHAR NOT NULL"),
    ("distance_m", "DOUBLE NOT NULL"),
    ("summary", "VARCHAR NOT NULL"),
    ("config_yaml", "VARCHAR NOT NULL"),
    ("timings", "VARCHAR NOT NULL"),
    ("log_sha256", "VARCHAR NOT NULL"),
    ("vlm_case_version", "VARCHAR NOT NULL"),
    ("results_version", "INTEGER NOT NULL"),
    ("stored_at", "TIMESTAMP DEFAULT current_timestamp"),
)
_NAMES = tuple(name for name, _ in _COLUMNS[:-1])


class StoreError(ConfigError):
    """A store that cannot be opened, is of another version, or holds an inconsistent run."""


def _duckdb() -> Any:
    import duckdb

    return duckdb


class ResultStore:
    """A store folder (see module docstring); use as a context manager, or call :meth:`close`.

    Args:
        path: the store's folder; created if it does not exist (or is empty).
        read_only: open for reading only (several readers may share a store).

    Raises:
        StoreError: ``path`` is a file or a folder that is not a store, the store is of
            another schema version, or another process holds it.
    """

    def __init__(self, path: Path, *, read_only: bool = False) -> None:
        self.path = Path(path)
        self._logs = self.path / LOGS_DIR
        database = self.path / DB_FILE
        if self.path.exists() and not self.path.is_dir():
            raise StoreError(f"{self.path}: is a file, not a store folder")
        if self.path.is_dir() and not database.exists() and any(self.path.iterdir()):
            raise StoreError(
                f"{self.path}: holds files but no {DB_FILE}; not a vlm-case store (give a new "
                "or empty folder)"
            )
        if read_only and not database.exists():
            raise StoreError(f"{self.path}: no {DB_FILE} (is this a vlm-case store?)")
        duckdb = _duckdb()
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._logs.mkdir(exist_ok=True)
        except OSError as error:
            raise StoreError(f"{self.path}: cannot create the store ({error.strerror})") from None
        try:
            self._db = duckdb.connect(str(database), read_only=read_only)
        except duckdb.IOException as error:
            raise StoreError(
                f"{database}: cannot be opened ({str(error).splitlines()[0]}); another "
                "process may be writing it"
            ) from None
        except duckdb.Error as error:
            raise StoreError(f"{database}: not a DuckDB database ({error})") from None
        try:
            self._check_or_create(read_only)
        except BaseException:
            self._db.close()
            raise
        if not read_only:  # this process holds the lock: temporaries are a killed writer's
            for stale in self._logs.glob(".*.tmp"):
                with contextlib.suppress(OSError):
                    stale.unlink()

    def _check_or_create(self, read_only: bool) -> None:
        tables = {
            row[0]
            for row in self._db.execute(
                "SELECT table_name FROM information_schema.tables"
            ).fetchall()
        }
        if not tables and not read_only:
            columns = ", ".join(f"{name} {kind}" for name, kind in _COLUMNS)
            self._db.execute("BEGIN TRANSACTION")
            self._db.execute("CREATE TABLE meta (name VARCHAR PRIMARY KEY, value VARCHAR)")
            self._db.execute(f"CREATE TABLE runs ({columns})")
            self._db.execute(f"CREATE TABLE sweeps ({_SWEEP_COLUMNS})")
            self._db.executemany(
                "INSERT INTO meta VALUES (?, ?)",
                [["schema_version", str(STORE_SCHEMA_VERSION)], ["created_by", __version__]],
            )
            self._db.execute("COMMIT")
            return
        if not {"meta", "runs"} <= tables:
            raise StoreError(f"{self.path / DB_FILE}: not a vlm-case store (no runs/meta tables)")
        meta = dict(self._db.execute("SELECT name, value FROM meta").fetchall())
        version = meta.get("schema_version", "")
        if version.isdigit() and int(version) in MIGRATIONS and not read_only:
            self._migrate(int(version))
            return
        if version != str(STORE_SCHEMA_VERSION):
            raise StoreError(
                f"{self.path}: store schema version {version or '?'} (written by vlm-case "
                f"{meta.get('created_by', '?')}); this vlm-case reads version "
                f"{STORE_SCHEMA_VERSION}"
                + (
                    " (open it once for writing to migrate it)"
                    if version.isdigit() and int(version) in MIGRATIONS
                    else " and has no migration from it: sweep into a new store"
                )
            )

    def _migrate(self, version: int) -> None:
        """Bring a store of an older schema version to this one, one step per transaction."""
        while version < STORE_SCHEMA_VERSION:
            self._db.execute("BEGIN TRANSACTION")
            MIGRATIONS[version](self._db)
            version += 1
            self._db.execute(
                "UPDATE meta SET value = ? WHERE name = 'schema_version'", [str(version)]
            )
            self._db.execute("COMMIT")

    def close(self) -> None:
        """Close the database (committed records are on disk already)."""
        self._db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def keys(self) -> set[str]:
        """The keys of every stored run."""
        return {row[0] for row in self._db.execute("SELECT key FROM runs").fetchall()}

    def __len__(self) -> int:
        return int(self._db.execute("SELECT count(*) FROM runs").fetchone()[0])

    def lost_keys(self, keys: set[str] | None = None) -> set[str]:
        """The stored runs (of ``keys``, or all) whose log file is missing, unreadable or not
        the one recorded: what a resume must run again rather than trust."""
        rows = self._db.execute("SELECT key, log_sha256 FROM runs").fetchall()
        lost = set()
        for key, digest in rows:
            if keys is not None and key not in keys:
                continue
            try:
                data = (self._logs / f"{key}.parquet").read_bytes()
            except OSError:
                lost.add(key)
                continue
            if hashlib.sha256(data).hexdigest() != digest:
                lost.add(key)
        return lost

    def add(self, record: RunRecord, *, replace: bool = False) -> bool:
        """Store a finished run (its log first, then its row); False if it was stored already.

        Args:
            record: the run.
            replace: replace a stored record of the same key (one whose log was lost), the
                old row deleted and the new one inserted in one transaction.
        """
        exists = self._db.execute("SELECT 1 FROM runs WHERE key = ?", [record.key]).fetchone()
        if exists and not replace:
            return False
        digest = hashlib.sha256(record.log_parquet).hexdigest()
        _write_atomically(self._logs / f"{record.key}.parquet", record.log_parquet)
        s = record.summary
        row = [
            record.key,
            s["scenario_id"],
            s["group"],
            s["condition"],
            s["town"],
            float(s["swept_speed_kph"]),
            s["controller"],
            s["solver"],
            s["context_backend"],
            int(s["seed"]),
            s["outcome"],
            s["paper_outcome"],
            float(s["distance_m"]),
            json.dumps(s, allow_nan=False),
            record.config_yaml,
            json.dumps(record.timings),
            digest,
            s["vlm_case_version"],
            int(s["results_version"]),
        ]
        placeholders = ", ".join("?" for _ in _NAMES)
        insert = f"INSERT OR IGNORE INTO runs ({', '.join(_NAMES)}) VALUES ({placeholders})"
        if not exists:
            self._db.execute(insert, row)
            return True
        self._db.execute("BEGIN TRANSACTION")
        try:
            self._db.execute("DELETE FROM runs WHERE key = ?", [record.key])
            self._db.execute(insert, row)
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")
        return True

    def add_sweep(self, sweep: dict[str, Any]) -> None:
        """Record a finished sweep (what it planned, ran and how long it took)."""
        names = (
            "started_at, finished_at, planned, skipped, executed, errors, wall_s, run_wall_s, "
            "executor, workers, machine, vlm_case_version"
        )
        values = [sweep[name.strip()] for name in names.split(",")]
        self._db.execute(
            f"INSERT INTO sweeps ({names}) VALUES ({', '.join('?' for _ in values)})", values
        )

    def sweeps(self) -> list[dict[str, Any]]:
        """The sweeps that wrote this store, oldest first."""
        cursor = self._db.execute("SELECT * FROM sweeps ORDER BY started_at")
        names = [column[0] for column in cursor.description]
        return [dict(zip(names, row, strict=True)) for row in cursor.fetchall()]

    def records(self, keys: set[str] | None = None) -> list[dict[str, Any]]:
        """Stored runs' summaries (each with its ``key`` and ``timings``), in key order.

        Args:
            keys: only these runs (all when None).
        """
        rows = self._db.execute("SELECT key, summary, timings FROM runs ORDER BY key").fetchall()
        out = []
        for key, summary, timings in rows:
            if keys is not None and key not in keys:
                continue
            record = json.loads(summary)
            record["key"] = key
            record["timings"] = json.loads(timings)
            out.append(record)
        return out

    def config_yaml(self, key: str) -> str:
        """The resolved configuration a stored run used."""
        row = self._db.execute("SELECT config_yaml FROM runs WHERE key = ?", [key]).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run {key}")
        return str(row[0])

    def log(self, key: str) -> RunLog:
        """A stored run's per-step log, checked against its record.

        Raises:
            StoreError: no such run, or its log file is missing or is not the one recorded.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        from vlm_case.episode.storage import RunFileError, table_log

        row = self._db.execute("SELECT log_sha256 FROM runs WHERE key = ?", [key]).fetchone()
        if row is None:
            raise StoreError(f"{self.path}: no run {key}")
        path = self._logs / f"{key}.parquet"
        try:
            data = path.read_bytes()
        except OSError:
            raise StoreError(f"{path}: missing (the store lost a run's log)") from None
        if hashlib.sha256(data).hexdigest() != row[0]:
            raise StoreError(f"{path}: is not the log recorded for run {key} (digest differs)")
        try:
            return table_log(pq.read_table(pa.BufferReader(data)), path, key, f"run {key}")
        except RunFileError as error:
            raise StoreError(str(error)) from None

    def orphan_logs(self) -> list[Path]:
        """Log files without a record (left by a process killed between the two writes)."""
        keys = self.keys()
        return sorted(p for p in self._logs.glob("*.parquet") if p.stem not in keys)


def _write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a flushed temporary file and a rename."""
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
