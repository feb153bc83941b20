"""A sweep: the planned runs that a store does not hold yet, executed and stored as each finishes.

Rerunning the same sweep skips every run already stored whose log is intact, runs again
those whose log was lost (missing, or not the one recorded) and completes the rest; a sweep
killed mid-way loses at most the runs in flight (see :mod:`vlm_case.experiments.store`). A
finished sweep is recorded in the store's history.
A run that raises is reported and not stored, so the next sweep tries it again.
"""

from __future__ import annotations

import collections
import datetime
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from vlm_case import __version__
from vlm_case.experiments.executors import ExecutorKind, check_executor, execute
from vlm_case.experiments.runs import RunFailure, RunSpec
from vlm_case.experiments.store import ResultStore


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did.

    Attributes:
        store: the store folder.
        planned: distinct runs planned.
        skipped: of those, already stored before this sweep, their logs checked.
        repaired: of those run now, the ones stored before whose log was lost (run again).
        executed: runs this sweep finished and stored.
        unsuccessful: of those, runs whose outcome is not ``success``.
        errors: runs that raised (not stored).
        wall_s: the sweep's wall time.
        run_wall_s: the runs' own wall time, summed over workers.
        nodes: runs executed per place (``local``, or each Ray node's address and id).
    """

    store: Path
    planned: int
    skipped: int
    executed: int
    unsuccessful: int
    errors: list[RunFailure] = field(default_factory=list)
    repaired: int = 0
    wall_s: float = 0.0
    run_wall_s: float = 0.0
    nodes: dict[str, int] = field(default_factory=dict)


class _Progress:
    """A progress bar on stderr (runs done, unsuccessful runs so far, ETA); silent off a TTY."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._bar = None
        if enabled and total:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn("runs"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("unsuccessful {task.fields[failures]}  errors {task.fields[errors]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=False,
            )
            self._task = self._bar.add_task("sweep", total=total, failures=0, errors=0)
            self._bar.start()

    def step(self, failures: int, errors: int) -> None:
        if self._bar is not None:
            self._bar.update(self._task, advance=1, failures=failures, errors=errors)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


def distinct(runs: list[RunSpec]) -> list[RunSpec]:
    """``runs`` without repeats of a key, in order."""
    seen: set[str] = set()
    out = []
    for spec in runs:
        if spec.key not in seen:
            seen.add(spec.key)
            out.append(spec)
    return out


def run_sweep(
    runs: list[RunSpec],
    store_path: Path,
    *,
    executor: ExecutorKind = ExecutorKind.LOCAL,
    workers: int = 1,
    address: str | None = None,
    progress: bool | None = None,
) -> SweepSummary:
    """Execute the runs ``store_path`` lacks and store each as it finishes.

    Args:
        runs: the planned runs (repeats of a key are run once).
        store_path: the store folder (created if new).
        executor: local processes or Ray.
        workers: processes (local) or CPUs of a local Ray instance.
        address: a Ray cluster to join.
        progress: show a progress bar (default: when stderr is a terminal).
    """
    check_executor(executor, workers, address)  # before the store is touched
    start = time.perf_counter()
    started_at = datetime.datetime.now(datetime.UTC).replace(tzinfo=None)
    planned = distinct(runs)
    with ResultStore(store_path) as store:
        stored = store.keys()
        lost = store.lost_keys({spec.key for spec in planned} & stored)
        todo = [spec for spec in planned if spec.key not in stored or spec.key in lost]
        show = sys.stderr.isatty() if progress is None else progress
        bar = _Progress(len(todo), show)
        executed = unsuccessful = 0
        errors: list[RunFailure] = []
        run_wall = 0.0
        nodes: collections.Counter[str] = collections.Counter()
        try:
            for _, result, where in execute(todo, executor, workers=workers, address=address):
                if isinstance(result, RunFailure):
                    errors.append(result)
                else:
                    store.add(result, replace=result.key in lost)
                    executed += 1
                    nodes[where] += 1
                    unsuccessful += result.summary["outcome"] != "success"
                    run_wall += result.timings["wall_s"]
                bar.step(unsuccessful, len(errors))
        finally:
            bar.close()
        wall = time.perf_counter() - start
        store.add_sweep(
            {
                "started_at": started_at,
                "finished_at": datetime.datetime.now(datetime.UTC).replace(tzinfo=None),
                "planned": len(planned),
                "skipped": len(planned) - len(todo),
                "executed": executed,
                "errors": len(errors),
                "wall_s": wall,
                "run_wall_s": run_wall,
                "executor": str(executor),
                "workers": workers,
                "machine": f"{platform.platform()}, {os.cpu_count()} CPUs",
                "vlm_case_version": __version__,
            }
        )
    return SweepSummary(
        store=Path(store_path),
        planned=len(planned),
        skipped=len(planned) - len(todo),
        executed=executed,
        unsuccessful=unsuccessful,
        errors=errors,
        repaired=len(lost),
        wall_s=wall,
        run_wall_s=run_wall,
        nodes=dict(nodes),
    )
