"""Benchmark: what the friction estimate costs the control loop.

Run: ``python benchmarks/bench_friction_estimate.py`` (prints figures; asserts nothing about
time).

1. One estimator update (sensor reading, likelihood over the mu grid, posterior, bounds)
   and one fusion, on a plant braking on snow: median and p99 over 2,000 updates.
2. Wall time of a whole run (Town04 N3 at 90 km/h, CASE-MPC, the oracle's context; the
   median of three) with the estimate off and on.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import replace

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.episode.compose import compose_run
from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.estimation.friction import FrictionEstimator
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.plant import Plant
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import initial_state


def update_times_s(count: int = 2000) -> list[float]:
    """Wall time of each update + fuse while the plant brakes on snow (restarted at 25 m/s)."""
    vehicle = VehicleConfig()
    estimator = FrictionEstimator(FrictionEstimateConfig(enabled=True), vehicle, 4.0, seed=0)
    plant = Plant(vehicle)
    times = []
    previous = 0.0
    for step in range(count):
        if step % 60 == 0:
            plant.reset(initial_state(vehicle, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=25.0))
            previous = 25.0
        state = plant.advance(steer_rad=0.002, accel_mps2=-1.7, friction=0.2)
        start = time.perf_counter()
        estimator.update(state, previous, 0.05, state.speed_mps * 0.05)
        estimator.fuse(0.8, step * 0.05)
        times.append(time.perf_counter() - start)
        previous = state.speed_mps
    return times


def run_time_s(enabled: bool) -> float:
    base = VlmCaseConfig()
    estimate = replace(base.context.friction_estimate, enabled=enabled)
    context = replace(base.context, backend="oracle", friction_estimate=estimate)
    config = replace(base, context=context, controller=replace(base.controller, name="case-mpc"))
    scenario = paper_scenario("town04", "N3", 90.0)
    start = time.perf_counter()
    compose_run(config, scenario, seed=0).drive()
    return time.perf_counter() - start


def main() -> None:
    times = np.array(update_times_s())
    run_time_s(False)  # compile and warm the caches once
    off = float(np.median([run_time_s(False) for _ in range(3)]))
    on = float(np.median([run_time_s(True) for _ in range(3)]))
    print(
        json.dumps(
            {
                "machine": f"{platform.machine()}, {platform.python_version()}",
                "update_median_ms": round(1e3 * float(np.median(times)), 3),
                "update_p99_ms": round(1e3 * float(np.percentile(times, 99)), 3),
                "run_off_s": round(off, 2),
                "run_on_s": round(on, 2),
            }
        )
    )


if __name__ == "__main__":
    main()
