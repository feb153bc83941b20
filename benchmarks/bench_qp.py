"""Benchmark: the real-time iteration's QP solvers alone, on the QPs of a recorded episode.

Records the episode of ``vlm-case bench mpc`` (Town04 C3 90 km/h, CASE-MPC under fatrop),
drives the ``rti`` mode over its observations once to capture every QP's stage blocks, then
solves those QPs in a loop with each direct solver (``ocp_ipm``, the default since results
version 6, and HPIPM), in this process, without Python between them. The figures are per QP
and per interior-point iteration; in the controller's loop a call costs more, because the rest
of a step evicts the solver's data from the caches between calls.

Run: ``python benchmarks/bench_qp.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.control.mpc import rti
from vlm_case.control.mpc.config import SolverKind
from vlm_case.control.mpc.hpipm_qp import DirectQp
from vlm_case.control.mpc.problem import build_problem
from vlm_case.experiments import bench


def _direct(solver: object) -> DirectQp:
    """The compiled QP solver inside an ``rti`` problem's solver (none without a compiler)."""
    direct = solver.direct_qp if isinstance(solver, rti.RealTimeIteration) else None
    if direct is None:
        raise SystemExit("no C compiler: the rti mode goes through conic, nothing to time")
    return direct


def _captured_blocks(config: VlmCaseConfig) -> list[np.ndarray]:
    """Every QP's blocks of the rti mode driven over the recorded episode's observations."""
    steps = bench.record_episode(config)
    controller = bench._mpc(bench._with_solver(config, SolverKind.RTI))
    direct = _direct(controller._problem.solver)
    blocks = []
    for observation, theta in steps:
        controller.act(observation, theta)
        blocks.append(direct.blocks)
    return blocks


def _direct_solver(config: VlmCaseConfig, name: str) -> DirectQp:
    """A problem of its own whose direct path uses the solver ``name``."""
    previous = rti.DIRECT_QP_SOLVER
    rti.DIRECT_QP_SOLVER = name
    try:
        controller = bench._mpc(bench._with_solver(config, SolverKind.RTI))
        problem = build_problem(controller.config, controller.envelope, True)
    finally:
        rti.DIRECT_QP_SOLVER = previous
    return _direct(problem.solver)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="passes over the QPs (best kept)")
    args = parser.parse_args()
    config = VlmCaseConfig()
    blocks = _captured_blocks(config)
    print(f"{platform.machine()}: {len(blocks)} QPs of town04-C3-90, best of {args.repeats}")
    print("solver    ms per QP  us per iteration  mean iterations  at the cap")
    figures = {}
    for name in ("ocp_ipm", "hpipm"):
        solver = _direct_solver(config, name)
        best, iterations, capped = np.inf, 0, 0
        for _ in range(args.repeats):
            start = time.perf_counter()
            results = [solver.solve_blocks(qp) for qp in blocks]
            best = min(best, time.perf_counter() - start)
            iterations = sum(count for _, count in results)
            capped = sum(status == 1 for status, _ in results)
        per_qp_ms, per_iteration_us = 1e3 * best / len(blocks), 1e6 * best / iterations
        mean = iterations / len(blocks)
        print(f"{name:8s} {per_qp_ms:10.3f} {per_iteration_us:17.1f} {mean:16.2f} {capped:11d}")
        figures[name] = {
            "ms_per_qp": per_qp_ms,
            "us_per_iteration": per_iteration_us,
            "mean_iterations": mean,
            "at_cap": capped,
        }
    print(json.dumps({"machine": platform.machine(), "qps": len(blocks), **figures}))


if __name__ == "__main__":
    main()
