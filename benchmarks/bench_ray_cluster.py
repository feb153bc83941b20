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
from pathlib import Path

from bench_sweep import plan, timed_sweep
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.local_cluster import local_cluster


def main() -> None:
    """Time the same sweep on two local workers and on a two-node cluster."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=60)
    parser.add_argument("--context", default="oracle")
    args = parser.parse_args()
    runs = plan(args.runs, args.context)
    print(f"{platform.platform()}, {os.cpu_count()} CPUs; {len(runs)} runs, context {args.context}")
    with tempfile.TemporaryDirectory() as folder:
        local_s, _ = timed_sweep(runs, Path(folder) / "store", ExecutorKind.LOCAL, workers=2)
    print(f"  local, 2 workers:          {local_s:7.1f} s wall")
    with local_cluster([1, 1]) as (address, _), tempfile.TemporaryDirectory() as folder:
        cluster_s, summary = timed_sweep(
            runs, Path(folder) / "store", ExecutorKind.RAY, address=address
        )
    spread = ", ".join(f"{n} on {node}" for node, n in sorted(summary.nodes.items()))
    print(f"  ray, 2 nodes x 1 CPU:      {cluster_s:7.1f} s wall ({spread})")
    ratio = cluster_s / local_s
    print(f"  cluster / local: {ratio:.3f} (target <= 1.15)")
    print(
        json.dumps({"runs": len(runs), "local_s": local_s, "cluster_s": cluster_s, "ratio": ratio})
    )


if __name__ == "__main__":
    main()
