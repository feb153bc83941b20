"""Benchmark: a sweep on a real two-node Ray cluster against two local workers, same runs.

Run: ``python benchmarks/bench_ray_cluster.py [--runs 60] [--context oracle]`` (prints
figures; asserts nothing about time).

The runs are ``bench_sweep.py``'s (CASE-MPC on the Town03 lead-braking scenarios). First the
local executor with 2 workers, then a cluster of two nodes with one CPU each, each its own
``ray start`` process on this machine (:mod:`vlm_case.experiments.local_cluster`), swept
through its address as ``--address`` does, each into a fresh store. The target: the cluster
within 15 % of the local pool's wall time; it prints the runs each node ran.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_sweep import plan
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.local_cluster import local_cluster
from vlm_case.experiments.runs import RunSpec
from vlm_case.experiments.sweep import SweepSummary, run_sweep


def _timed(
    runs: list[RunSpec], folder: str, executor: ExecutorKind, **where: Any
) -> tuple[float, SweepSummary]:
    start = time.perf_counter()
    summary = run_sweep(runs, Path(folder) / "store", executor=executor, progress=False, **where)
    wall = time.perf_counter() - start
    assert not summary.errors, summary.errors[0].detail
    return wall, summary


def main() -> None:
    """Time the same sweep on two local workers and on a two-node cluster."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=60)
    parser.add_argument("--context", default="oracle")
    args = parser.parse_args()
    runs = plan(args.runs, args.context)
    print(f"{platform.platform()}, {os.cpu_count()} CPUs; {len(runs)} runs, context {args.context}")
    with tempfile.TemporaryDirectory() as folder:
        local_s, _ = _timed(runs, folder, ExecutorKind.LOCAL, workers=2)
    print(f"  local, 2 workers:          {local_s:7.1f} s wall")
    with local_cluster([1, 1]) as (address, _), tempfile.TemporaryDirectory() as folder:
        cluster_s, summary = _timed(runs, folder, ExecutorKind.RAY, address=address)
    spread = ", ".join(f"{n} on {node}" for node, n in sorted(summary.nodes.items()))
    print(f"  ray, 2 nodes x 1 CPU:      {cluster_s:7.1f} s wall ({spread})")
    ratio = cluster_s / local_s
    print(f"  cluster / local: {ratio:.3f} (target <= 1.15)")
    print(
        json.dumps({"runs": len(runs), "local_s": local_s, "cluster_s": cluster_s, "ratio": ratio})
    )


if __name__ == "__main__":
    main()
