"""Benchmark: how a sweep scales with workers, locally and on Ray, and where a run's time goes.

Run: ``python benchmarks/bench_sweep.py [--runs 24] [--context oracle]`` (prints figures;
asserts nothing about time).

The sweep is the lead-braking group's Town03 scenarios (C1-C3 at 40, 50, 60 km/h) with
CASE-MPC over as many seeds as ``--runs`` needs, into a fresh store each time, with:
the local executor with 1 and 2 workers, and Ray (a local instance) with 1 and 2 workers.
Each prints its wall time and its speed-up over one worker of the same executor; the target
is within 15 % of N times faster with N workers (N = the cores). Then the runs' own time
split: composing (the first run of a worker loads its solver), the controller's decisions,
the rest of the drive (plant, context, loop, logging), encoding the log.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.runs import RunSpec, plan_runs
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import SweepSummary, run_sweep
from vlm_case.scenarios.catalogue import paper_spec


def plan(n_runs: int, context: str) -> list[RunSpec]:
    """``n_runs`` CASE-MPC runs of the Town03 lead-braking scenarios."""
    default = VlmCaseConfig()
    config = replace(default, context=replace(default.context, backend=context))
    specs = [paper_spec("town03", c, s) for c in ("C1", "C2", "C3") for s in (40.0, 50.0, 60.0)]
    seeds = tuple(range(-(-n_runs // len(specs))))
    return plan_runs(specs, ("case-mpc",), seeds, config)[:n_runs]


def timed_sweep(
    runs: list[RunSpec], store: Path, executor: ExecutorKind, **where: Any
) -> tuple[float, SweepSummary]:
    """One sweep of ``runs`` into a fresh ``store``: its wall time and summary (no errors)."""
    start = time.perf_counter()
    summary = run_sweep(runs, store, executor=executor, progress=False, **where)
    wall = time.perf_counter() - start
    assert not summary.errors, summary.errors[0].detail
    return wall, summary


def main() -> None:
    """Time the sweep under each executor and worker count."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=24)
    parser.add_argument("--context", default="oracle")
    args = parser.parse_args()
    runs = plan(args.runs, args.context)
    cores = os.cpu_count() or 1
    print(f"{platform.platform()}, {cores} CPUs; {len(runs)} runs, context {args.context}")
    results: dict[str, float] = {}
    timings: dict[str, float] = {}
    for kind in (ExecutorKind.LOCAL, ExecutorKind.RAY):
        for workers in sorted({1, cores}):
            with tempfile.TemporaryDirectory() as folder:
                wall, _ = timed_sweep(runs, Path(folder) / "store", kind, workers=workers)
                with ResultStore(Path(folder) / "store", read_only=True) as store:
                    for record in store.records():
                        for key, value in record["timings"].items():
                            timings[key] = timings.get(key, 0.0) + value
            results[f"{kind}-{workers}"] = wall
            one = results[f"{kind}-1"]
            print(
                f"  {kind:5s} {workers} worker(s): {wall:7.1f} s wall, "
                f"{wall / len(runs):5.2f} s per run, speed-up {one / wall:4.2f} "
                f"(ideal {workers})"
            )
    total = timings["wall_s"]
    print(
        "where the runs' time went (all sweeps): "
        f"compose {100 * timings['compose_s'] / total:.1f} %, "
        f"controller {100 * timings['controller_s'] / total:.1f} %, "
        f"plant/context/loop/log "
        f"{100 * (timings['drive_s'] - timings['controller_s']) / total:.1f} %, "
        f"encode {100 * timings['encode_s'] / total:.1f} %"
    )
    print(json.dumps({"runs": len(runs), "cores": cores, "wall_s": results}))


if __name__ == "__main__":
    main()
