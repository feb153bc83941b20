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
from vlm_case.validation import ConfigError, write_failure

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


class _Database:
    """A DuckDB connection whose every failure is a :class:`StoreError` naming the file."""

    def __init__(self, connection: Any, path: Path) -> None:
        self._connection = connection
        self._path = path

    def _failed(self, error: Exception) -> StoreError:
        text = " ".join(str(error).split())[:200]
        if "Could not read" in text or "orrupt" in text or "checksum" in text:
            return StoreError(
                f"{self._path}: damaged ({text}); restore it from a copy or sweep into a new store"
            )
        return StoreError(f"{self._path}: {text}")

    def execute(self, sql: str, parameters: list[Any] | None = None) -> list[Any]:
        """Run one statement; its rows (fetched here, so a failure while reading is caught)."""
        duckdb = _duckdb()
        try:
            cursor = (
                self._connection.execute(sql, parameters)
                if parameters
                else (self._connection.execute(sql))
            )
            return list(cursor.fetchall()) if cursor.description else []
        except duckdb.Error as error:
            raise self._failed(error) from None

    def named_rows(self, sql: str) -> list[dict[str, Any]]:
        """The rows of a query as mappings of column name to value."""
        duckdb = _duckdb()
        try:
            cursor = self._connection.execute(sql)
            names = [column[0] for column in cursor.description]
            return [dict(zip(names, row, strict=True)) for row in cursor.fetchall()]
        except duckdb.Error as error:
            raise self._failed(error) from None

    def executemany(self, sql: str, rows: list[list[Any]]) -> None:
        duckdb = _duckdb()
        try:
            self._connection.executemany(sql, rows)
        except duckdb.Error as error:
            raise self._failed(error) from None

    def close(self) -> None:
        self._connection.close()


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
            self._db = _Database(duckdb.connect(str(database), read_only=read_only), database)
        except duckdb.Error as error:
            raise StoreError(f"{database}: {_open_failure(database, error)}") from None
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
            row[0] for row in self._db.execute("SELECT table_name FROM information_schema.tables")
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
        meta = dict(self._db.execute("SELECT name, value FROM meta"))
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
        return {row[0] for row in self._db.execute("SELECT key FROM runs")}

    def __len__(self) -> int:
        return int(self._db.execute("SELECT count(*) FROM runs")[0][0])

    def lost_keys(self, keys: set[str] | None = None) -> set[str]:
        """The stored runs (of ``keys``, or all) whose log file is missing, unreadable or not
        the one recorded: what a resume must run again rather than trust."""
        rows = self._db.execute("SELECT key, log_sha256 FROM runs")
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
        exists = self._db.execute("SELECT 1 FROM runs WHERE key = ?", [record.key])
        if exists and not replace:
            return False
        digest = hashlib.sha256(record.log_parquet).hexdigest()
        try:
            _write_atomically(self._logs / f"{record.key}.parquet", record.log_parquet)
        except OSError as error:
            raise write_failure(
                f"{self.path}: run {record.key}",
                error,
                "the store holds every run stored before it, whole; rerun to go on",
            ) from None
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
        return self._db.named_rows("SELECT * FROM sweeps ORDER BY started_at")

    def records(self, keys: set[str] | None = None) -> list[dict[str, Any]]:
        """Stored runs' summaries (each with its ``key`` and ``timings``), in key order.

        Args:
            keys: only these runs (all when None).
        """
        rows = self._db.execute("SELECT key, summary, timings FROM runs ORDER BY key")
        out = []
        for key, summary, timings in rows:
            if keys is not None and key not in keys:
                continue
            record = self._stored_json(key, "summary", summary)
            missing = [name for name in SUMMARY_KEYS if name not in record]
            if missing:
                raise StoreError(
                    f"{self.path}: run {key}: its summary lacks {', '.join(missing[:5])} "
                    "(a damaged store: restore it from a copy or sweep into a new store)"
                )
            record["key"] = key
            record["timings"] = self._stored_json(key, "timings", timings)
            out.append(record)
        return out

    def _stored_json(self, key: str, what: str, text: str) -> dict[str, Any]:
        """A stored JSON object of run ``key``, or a StoreError naming the store and run."""
        try:
            value = json.loads(text)
        except (TypeError, ValueError, RecursionError):
            value = None
        if not isinstance(value, dict):
            raise StoreError(
                f"{self.path}: run {key}: its {what} is not a JSON object (a damaged store: "
                "restore it from a copy or sweep into a new store)"
            )
        return value

    def config_yaml(self, key: str) -> str:
        """The resolved configuration a stored run used."""
        rows = self._db.execute("SELECT config_yaml FROM runs WHERE key = ?", [key])
        row = rows[0] if rows else None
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

        rows = self._db.execute("SELECT log_sha256 FROM runs WHERE key = ?", [key])
        row = rows[0] if rows else None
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


SUMMARY_KEYS = (
    "scenario_id",
    "group",
    "condition",
    "town",
    "swept_speed_kph",
    "controller",
    "solver",
    "context_backend",
    "seed",
    "outcome",
    "paper_outcome",
    "distance_m",
    "vlm_case_version",
    "results_version",
)
"""What every stored summary holds (the row's columns are drawn from them)."""


def _open_failure(database: Path, error: Exception) -> str:
    """Why DuckDB could not open ``database``, said plainly."""
    text = " ".join(str(error).split())
    if "lock" in text.lower():
        return f"another process is writing it ({text[:200]})"
    if "not a valid DuckDB database" in text:
        try:
            size = database.stat().st_size
        except OSError:
            size = -1
        what = "empty (0 bytes)" if size == 0 else "not a DuckDB database"
        return f"{what}; not a vlm-case store: restore it from a copy or sweep into a new store"
    if "permission" in text.lower() or "read-only" in text.lower():
        return f"cannot be opened for writing ({text[:200]}); open it read-only or copy it"
    return f"cannot be opened ({text[:200]})"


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
