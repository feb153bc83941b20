"""Benchmark: full closed-loop episodes with the reference controller, simulated s per wall s.

Run: ``python benchmarks/bench_episode.py`` (prints figures; asserts nothing about time).
"""

from __future__ import annotations

import json
import platform
import time

from vlm_case.control.pure_pursuit.controller import PurePursuitController
from vlm_case.episode.compose import run_episode
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.route import load_route

CASES = (("town04", "N1", 90.0), ("town04", "L3", 80.0), ("town03", "C2", 50.0))


def main() -> None:
    """Run each case once and print its real-time factor."""
    cases: list[dict[str, object]] = []
    total_sim, total_wall = 0.0, 0.0
    for town, condition, speed in CASES:
        route = load_route(town)
        scenario = paper_scenario(town, condition, speed)
        start = time.perf_counter()
        result = run_episode(scenario, PurePursuitController(route), route=route)
        wall = time.perf_counter() - start
        simulated = result.metrics.duration_s
        total_sim, total_wall = total_sim + simulated, total_wall + wall
        print(
            f"{scenario.scenario_id:16s} {result.outcome:15s} {simulated:6.1f} s simulated in "
            f"{wall:5.2f} s: {simulated / wall:6.1f} x real time"
        )
        cases.append({"scenario": scenario.scenario_id, "simulated_s": simulated, "wall_s": wall})
    print(f"all: {total_sim / total_wall:.1f} x real time")
    factor = total_sim / total_wall
    print(
        json.dumps(
            {"machine": platform.machine(), "episode_realtime_factor": factor, "cases": cases}
        )
    )


if __name__ == "__main__":
    main()
