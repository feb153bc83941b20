"""Benchmark: simulated seconds per wall second of the plant, against CommonRoad's STD.

Run: ``python benchmarks/bench_plant.py`` (prints figures; asserts nothing about time).
The reference is CommonRoad's pure-Python ``vehicle_dynamics_std`` stepped with the same
fixed-step RK4 at 1 ms (their model, our integrator), which is how it would sit in a loop.
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from vlm_case.codegen import CompileMode
from vlm_case.sim.plant import Plant
from vlm_case.vehicle.state import initial_state

SIM_SECONDS = 20.0


def _ours(backend: CompileMode) -> float:
    plant = Plant(backend=backend)
    plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=20.0))
    periods = round(SIM_SECONDS / plant.period_s)
    start = time.perf_counter()
    for k in range(periods):
        plant.advance(steer_rad=0.02 * np.sin(0.05 * k), accel_mps2=0.3, friction=0.6)
    return SIM_SECONDS / (time.perf_counter() - start)


def _commonroad(sim_seconds: float) -> float:
    from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
    from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std

    p = parameters_vehicle2()
    x = np.array(initial_state(Plant().parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=20.0)[:9])
    dt = 0.001
    steps = round(sim_seconds / dt)
    start = time.perf_counter()
    for k in range(steps):
        u = [0.02 * np.cos(0.05 * k * dt / 0.05), 0.3]
        k1 = np.array(vehicle_dynamics_std(list(x), u, p))
        k2 = np.array(vehicle_dynamics_std(list(x + 0.5 * dt * k1), u, p))
        k3 = np.array(vehicle_dynamics_std(list(x + 0.5 * dt * k2), u, p))
        k4 = np.array(vehicle_dynamics_std(list(x + dt * k3), u, p))
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return sim_seconds / (time.perf_counter() - start)


def main() -> None:
    """Print simulated-seconds per wall-second for each backend and the reference."""
    compiled = _ours(CompileMode.COMPILED)
    interpreted = _ours(CompileMode.INTERPRETED)
    reference = _commonroad(2.0)
    figures = {
        "machine": platform.machine(),
        "plant_compiled_realtime_factor": compiled,
        "plant_interpreted_realtime_factor": interpreted,
        "commonroad_std_python_rk4_realtime_factor": reference,
        "speedup_compiled_vs_commonroad": compiled / reference,
        "speedup_interpreted_vs_commonroad": interpreted / reference,
    }
    print(f"plant, compiled:      {compiled:8.1f} x real time (RK4 at 1 ms, 50 ms periods)")
    print(f"plant, interpreted:   {interpreted:8.1f} x real time")
    print(f"CommonRoad STD (py):  {reference:8.2f} x real time (same RK4 at 1 ms)")
    print(
        f"speed-up: {compiled / reference:.0f}x compiled, {interpreted / reference:.0f}x "
        "interpreted"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
