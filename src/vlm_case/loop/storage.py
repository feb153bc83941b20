"""A run on disk: ``log.parquet`` (per-step), ``summary.json`` (outcome, metrics), ``config.yaml``.

Writing is atomic per file (write to a temporary name, then rename), so an interrupted run
never leaves a half-written file behind that a later reader would trust. Reading validates
the files: a missing column, an unknown outcome or a malformed summary is a clear error.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from numpy.typing import NDArray

from vlm_case.loop.episode import LOG_COLUMNS, EpisodeResult
from vlm_case.loop.outcome import Outcome
from vlm_case.validation import ConfigError, json_safe

FloatArray = NDArray[np.float64]

LOG_FILE = "log.parquet"
SUMMARY_FILE = "summary.json"
CONFIG_FILE = "config.yaml"
SUMMARY_KEYS = ("scenario_id", "controller", "seed", "outcome", "route_start_s_m")
"""Summary fields every reader relies on."""


class RunFileError(ConfigError):
    """A stored run is missing or malformed."""


@dataclass(frozen=True)
class StoredRun:
    """A run read back from disk."""

    directory: Path
    summary: dict[str, Any]
    log: dict[str, FloatArray]
    config: dict[str, Any]


def _atomic_write(path: Path, data: bytes) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_bytes(data)
    os.replace(partial, path)


def write_run(result: EpisodeResult, directory: Path, config: dict[str, Any]) -> Path:
    """Write a run's log, summary and resolved configuration into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    table = pa.table({name: pa.array(result.log[name]) for name in LOG_COLUMNS})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    _atomic_write(directory / LOG_FILE, sink.getvalue().to_pybytes())
    summary = json.dumps(json_safe(result.summary()), indent=2, allow_nan=False)
    _atomic_write(directory / SUMMARY_FILE, summary.encode())
    _atomic_write(directory / CONFIG_FILE, yaml.safe_dump(config, sort_keys=False).encode())
    return directory


def read_run(directory: Path) -> StoredRun:
    """Read and validate a run written by :func:`write_run`."""
    for name in (LOG_FILE, SUMMARY_FILE):
        if not (directory / name).is_file():
            raise RunFileError(f"{directory}: no {name} (is this a vlm-case run directory?)")
    try:
        summary = json.loads((directory / SUMMARY_FILE).read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise RunFileError(f"{directory / SUMMARY_FILE}: not valid JSON ({error.msg})") from None
    if not isinstance(summary, dict):
        raise RunFileError(f"{directory / SUMMARY_FILE}: expected a JSON object")
    missing_keys = [key for key in SUMMARY_KEYS if key not in summary]
    if missing_keys:
        raise RunFileError(f"{directory / SUMMARY_FILE}: missing {', '.join(missing_keys)}")
    if summary["outcome"] not in {str(outcome) for outcome in Outcome}:
        raise RunFileError(f"{directory / SUMMARY_FILE}: unknown outcome {summary['outcome']!r}")
    try:
        table = pq.read_table(directory / LOG_FILE)
    except (pa.ArrowInvalid, OSError) as error:
        raise RunFileError(f"{directory / LOG_FILE}: not a Parquet file ({error})") from None
    missing = [name for name in LOG_COLUMNS if name not in table.column_names]
    if missing:
        raise RunFileError(f"{directory / LOG_FILE}: missing column(s) {', '.join(missing)}")
    log = {name: table.column(name).to_numpy().astype(np.float64) for name in LOG_COLUMNS}
    config_path = directory / CONFIG_FILE
    config = (
        yaml.safe_load(config_path.read_text(encoding="utf-8")) if config_path.is_file() else {}
    )
    return StoredRun(directory=directory, summary=summary, log=log, config=config or {})
