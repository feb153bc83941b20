"""A study's runs swept into its store and read back (records, and per-step logs)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.runs import RunSpec
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import SweepSummary, run_sweep
from vlm_case.loop.log_schema import RunLog


@dataclass(frozen=True)
class StoredRuns:
    """What a sweep left in the store for the planned runs (a failed run is absent)."""

    sweep: SweepSummary
    records: dict[str, dict[str, Any]]
    logs: dict[str, RunLog]


def sweep_and_read(
    runs: list[RunSpec],
    store_path: Path,
    *,
    executor: ExecutorKind,
    workers: int,
    address: str | None,
    progress: bool | None,
    logs: bool = True,
) -> StoredRuns:
    """Run what the store lacks of ``runs``, then read every stored record (and, with
    ``logs``, every stored log)."""
    summary = run_sweep(
        runs, store_path, executor=executor, workers=workers, address=address, progress=progress
    )
    keys = {run.key for run in runs}
    with ResultStore(store_path, read_only=True) as store:
        records = {record["key"]: record for record in store.records(keys)}
        read = {key: store.log(key) for key in records} if logs else {}
    return StoredRuns(summary, records, read)
