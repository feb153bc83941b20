"""A run on disk: ``log.parquet`` (per-step), ``summary.json`` (outcome, metrics), ``config.yaml``.

A run folder always holds one whole run:

1. The files are written into a fresh staging folder beside the target (``.NAME.staging-*``),
   then the staging folder is renamed into place. An existing target is refused unless
   ``overwrite`` is given, and only a vlm-case run folder (or an empty one) is ever replaced:
   it is renamed aside first and deleted after the new run is in place. A process killed at
   any moment leaves the old run, the new run, or no run under the name; never a mix.
2. The three files are tied together: the summary names the run's id, which the log's
   metadata repeats, and the SHA-256 of ``config.yaml``. :func:`read_run` refuses a folder
   whose files disagree, and a log written with another schema version.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vlm_case.config import dump_config
from vlm_case.episode.result import EpisodeResult
from vlm_case.folders import MARKER_MAX_BYTES, Ownership, refusal, remove_owned
from vlm_case.loop.log_schema import (
    COLUMN_KINDS,
    LOG_COLUMNS,
    LOG_SCHEMA_VERSION,
    ColumnKind,
    RunLog,
)
from vlm_case.loop.outcome import Outcome
from vlm_case.outputs import output_path
from vlm_case.user_files import load_yaml_text, read_text_file, read_user_bytes
from vlm_case.validation import (
    ConfigError,
    InvalidInputError,
    WriteFaultError,
    json_safe,
    write_failure,
)

LOG_FILE = "log.parquet"
SUMMARY_FILE = "summary.json"
CONFIG_FILE = "config.yaml"
RUN_FILES = (LOG_FILE, SUMMARY_FILE, CONFIG_FILE)
VIDEO_FILES = ("video.mp4", "video.gif")
"""The names ``vlm-case run --video auto`` gives a run's video inside its folder."""
PLOT_FILE = "run.png"
"""Where ``vlm-case plot`` draws a run by default: inside its folder."""
SUMMARY_KEYS = ("scenario_id", "controller", "seed", "outcome", "route_start_s_m", "run_id")
"""Summary fields every reader relies on."""

_META_RUN_ID = b"vlm_case.run_id"
_META_SCHEMA = b"vlm_case.log_schema_version"


class RunFileError(ConfigError):
    """A stored run is missing, malformed, inconsistent or of another version."""


@dataclass(frozen=True)
class StoredRun:
    """A run read back from disk."""

    directory: Path
    summary: dict[str, Any]
    log: RunLog
    config: dict[str, Any]


def _is_run_marker(summary: bytes, directory: Path) -> bool:
    """Whether a folder's ``summary.json`` is one this tool wrote for the folder's
    ``config.yaml``: a run id and the digest of that configuration."""
    try:
        value = json.loads(summary)
    except (UnicodeDecodeError, ValueError, RecursionError):
        return False
    if not isinstance(value, dict):
        return False
    run_id, digest = value.get("run_id"), value.get("config_sha256")
    if not (isinstance(run_id, str) and len(run_id) == 32 and _is_hex(run_id)):
        return False
    config = directory / CONFIG_FILE
    if config.is_symlink() or not config.is_file() or config.stat().st_size > MARKER_MAX_BYTES:
        return False
    return digest == hashlib.sha256(config.read_bytes()).hexdigest()


def _is_hex(text: str) -> bool:
    return all(character in "0123456789abcdef" for character in text)


RUN_FOLDER = Ownership(
    what="a vlm-case run folder",
    marker=SUMMARY_FILE,
    is_marker=_is_run_marker,
    files=frozenset({*RUN_FILES, *VIDEO_FILES, PLOT_FILE}),
)
"""A run folder: its summary names a run id and the digest of its config.yaml, and it holds
nothing but the run's files (and its video and plot)."""


def _remove_stale_siblings(directory: Path) -> None:
    """Delete staging and replaced folders of ``directory`` left by killed processes."""
    for sibling in directory.parent.glob(f".{directory.name}.*-*"):
        kind, _, pid = sibling.name.rpartition("-")
        if not kind.endswith((".staging", ".replaced")) or not pid.isdigit():
            continue
        if _process_alive(int(pid)):
            continue
        if kind.endswith(".staging"):
            shutil.rmtree(sibling, ignore_errors=True)  # a name only this tool gives
        else:
            remove_owned(sibling, RUN_FOLDER)  # a replaced run: only its files


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # it exists but belongs to someone else
    return True


@contextlib.contextmanager
def run_directory(directory: Path, *, overwrite: bool = False) -> Iterator[Path]:
    """A staging folder for a run's files, renamed into ``directory`` when the block ends.

    The checks happen on entry, before any simulation: the target must not exist (unless
    ``overwrite`` and it is a run folder this tool wrote, holding nothing else), its parent
    must be a writable folder. They are made again before the target is replaced, so a
    folder that changed while the run ran is left as it is. If the block raises, the staging
    folder is removed and the target is left as it was. Of a replaced folder only the run's
    own files are deleted.

    Raises:
        RunFileError: the target exists (and is not a run folder, or ``overwrite`` is off),
            is a file, lies under a file or is not writable.
    """
    try:
        directory = output_path(Path(directory), "run folder", replaced=True)
    except InvalidInputError as error:
        raise RunFileError(str(error)) from None
    if directory.exists():
        if not directory.is_dir():
            raise RunFileError(f"{directory}: exists and is not a folder")
        if not overwrite:
            raise RunFileError(f"{directory}: already exists (pass --overwrite to replace it)")
        _check_replaceable(directory)
    parent = directory.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise RunFileError(f"{directory}: cannot create it (a parent is a file)") from None
    except OSError as error:
        raise RunFileError(f"{directory}: cannot create it ({error.strerror})") from None
    _remove_stale_siblings(directory)
    staging = parent / f".{directory.name}.staging-{os.getpid()}"
    try:
        staging.mkdir()
    except FileExistsError:
        shutil.rmtree(staging)
        staging.mkdir()
    except OSError as error:
        raise RunFileError(f"{directory}: cannot write into {parent} ({error.strerror})") from None
    try:
        yield staging
        if directory.exists():
            _check_replaceable(directory, " (it changed while the run ran; the run is not kept)")
    except WriteFaultError as error:
        shutil.rmtree(staging, ignore_errors=True)
        raise WriteFaultError(f"{directory}: {error}") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    replaced = parent / f".{directory.name}.replaced-{os.getpid()}"
    try:
        if directory.exists():
            os.replace(directory, replaced)
        os.replace(staging, directory)
    except OSError as error:
        shutil.rmtree(staging, ignore_errors=True)
        if replaced.exists() and not directory.exists():
            os.replace(replaced, directory)
        raise write_failure(str(directory), error, "it is as it was") from None
    remove_owned(replaced, RUN_FOLDER)


def _check_replaceable(directory: Path, why: str = "") -> None:
    reason = refusal(directory, RUN_FOLDER)
    if reason:
        raise RunFileError(reason + why)


def write_run_files(result: EpisodeResult, folder: Path) -> None:
    """Write a run's log, summary and resolved configuration into ``folder`` (a staging one).

    Raises:
        WriteFaultError: a file could not be written (a full disk, a read-only folder).
    """
    run_id = uuid.uuid4().hex
    config_text = dump_config(result.config)
    summary = {
        **result.summary(),
        "run_id": run_id,
        "config_sha256": hashlib.sha256(config_text.encode()).hexdigest(),
    }
    text = json.dumps(json_safe(summary), indent=2, allow_nan=False)
    try:
        pq.write_table(log_table(result.log, run_id), folder / LOG_FILE)
        (folder / CONFIG_FILE).write_text(config_text, encoding="utf-8")
        (folder / SUMMARY_FILE).write_text(text + "\n", encoding="utf-8")
    except OSError as error:
        raise write_failure("its files", error, "nothing was written there") from None


def write_run(result: EpisodeResult, directory: Path, *, overwrite: bool = False) -> Path:
    """Write a whole run into ``directory`` (see :func:`run_directory`); returns the folder."""
    with run_directory(directory, overwrite=overwrite) as staging:
        write_run_files(result, staging)
    return Path(directory)


def _read_summary(path: Path) -> dict[str, Any]:
    text = read_text_file(path, "run summary", RunFileError, max_bytes=MARKER_MAX_BYTES)
    try:
        summary = json.loads(text)
    except json.JSONDecodeError as error:
        raise RunFileError(f"{path}: not valid JSON ({error})") from None
    except RecursionError:
        raise RunFileError(f"{path}: nested too deeply to be a run summary") from None
    if not isinstance(summary, dict):
        raise RunFileError(f"{path}: expected a JSON object")
    missing_keys = [key for key in SUMMARY_KEYS if key not in summary]
    if missing_keys:
        raise RunFileError(f"{path}: missing {', '.join(missing_keys)}")
    if summary["outcome"] not in {str(outcome) for outcome in Outcome}:
        raise RunFileError(f"{path}: unknown outcome {summary['outcome']!r}")
    return summary


def log_table(log: RunLog, run_id: str) -> pa.Table:
    """A run's log as an Arrow table, its metadata naming the run and the schema version."""
    arrays = {
        name: pa.array(log[name].tolist() if COLUMN_KINDS[name] is ColumnKind.TEXT else log[name])
        for name in LOG_COLUMNS
    }
    return pa.table(arrays).replace_schema_metadata(
        {_META_RUN_ID: run_id.encode(), _META_SCHEMA: str(LOG_SCHEMA_VERSION).encode()}
    )


LOG_MAX_BYTES = 256 << 20
"""The largest run log read (a run of the paper's is about 0.3 MB; the longest run a speed
above the minimum allows, a few tens of MB)."""


def _read_log(path: Path, run_id: str) -> RunLog:
    data = read_user_bytes(path, "run log", RunFileError, max_bytes=LOG_MAX_BYTES)
    try:
        table = pq.read_table(pa.BufferReader(data))
    except (pa.ArrowInvalid, OSError) as error:
        raise RunFileError(f"{path}: not a Parquet file ({error})") from None
    return table_log(table, path, run_id, f"{path.parent / SUMMARY_FILE}")


def table_log(table: pa.Table, path: Path, run_id: str, owner: str) -> RunLog:
    """The log in ``table`` (read from ``path``), checked to be ``run_id``'s and of this schema.

    Raises:
        RunFileError: another schema version, another run's log, or missing columns.
    """
    metadata = table.schema.metadata or {}
    version = metadata.get(_META_SCHEMA, b"1").decode()
    if version != str(LOG_SCHEMA_VERSION):
        raise RunFileError(
            f"{path}: log schema version {version}, but this vlm-case reads version "
            f"{LOG_SCHEMA_VERSION}; rerun the run with this version"
        )
    if metadata.get(_META_RUN_ID, b"").decode() != run_id:
        raise RunFileError(
            f"{path}: belongs to another run than {owner} (the two were mixed; rerun it)"
        )
    missing = [name for name in LOG_COLUMNS if name not in table.column_names]
    if missing:
        raise RunFileError(f"{path}: missing column(s) {', '.join(missing)}")
    log: RunLog = {}
    for name in LOG_COLUMNS:
        kind = COLUMN_KINDS[name]
        values = table.column(name)
        log[name] = (
            np.asarray(values.to_pylist(), dtype=object)
            if kind is ColumnKind.TEXT
            else values.to_numpy().astype(kind.dtype)
        )
    return log


def read_run(directory: Path) -> StoredRun:
    """Read and validate a run written by :func:`write_run`.

    Raises:
        RunFileError: a file is missing or malformed, the files belong to different runs, or
            the log was written with another schema version.
    """
    directory = Path(directory)
    for name in RUN_FILES:
        if not (directory / name).is_file():
            raise RunFileError(f"{directory}: no {name} (is this a vlm-case run folder?)")
    summary = _read_summary(directory / SUMMARY_FILE)
    log = _read_log(directory / LOG_FILE, str(summary["run_id"]))
    config_bytes = read_user_bytes(
        directory / CONFIG_FILE, "run configuration", RunFileError, max_bytes=MARKER_MAX_BYTES
    )
    if hashlib.sha256(config_bytes).hexdigest() != summary.get("config_sha256"):
        raise RunFileError(
            f"{directory / CONFIG_FILE}: is not the configuration of this run "
            "(its digest differs from the summary's)"
        )
    try:
        config = load_yaml_text(config_bytes.decode("utf-8"), str(directory / CONFIG_FILE))
    except (ConfigError, UnicodeDecodeError) as error:
        raise RunFileError(f"{directory / CONFIG_FILE}: not valid YAML ({error})") from None
    if not isinstance(config, dict):
        raise RunFileError(f"{directory / CONFIG_FILE}: expected a mapping")
    return StoredRun(directory=directory, summary=summary, log=log, config=config)
