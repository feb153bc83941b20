"""Benchmark: the context pipeline's cost to the control loop.

Run: ``python benchmarks/bench_context.py`` (prints figures; asserts nothing about time).

1. Control-step latency on the wall clock (``context.realtime``) with an idle backend (the
   oracle) and with a busy one (a backend that sleeps 1.5 s per frame, its frames every
   2 s): p50 / p99 of observe + act + apply, the pacing sleep excluded, over three
   alternating 20 s runs of each (Town03 N1 at 40 km/h, CASE-MPC), the first 2 s of each
   left out.
2. The embedded classifier's inference time per frame on one core (the resize included), for
   the 320 x 180 frames the loop renders and for 1280 x 720 ones.
3. Wall time of a whole run (Town03 C3 at 40 km/h and Town04 N3 at 90 km/h, CASE-MPC; the
   median of three) with the oracle and with the classifier in the loop (composition, the
   camera's renderer and every frame included).
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import replace

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core for the classifier's BLAS

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends import BackendAnswer, ContextRequest
from vlm_case.context.backends.classifier import ClassifierBackend
from vlm_case.episode.compose import compose_run
from vlm_case.scenarios.catalogue import paper_scenario


class SleepyOracle:
    """The truth, after 1.5 s of wall time (a slow VLM)."""

    name = "sleepy"
    image_size = None

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        del rng
        return 1.5

    def infer(self, request: ContextRequest) -> BackendAnswer:
        time.sleep(1.5)
        return BackendAnswer(request.frame_id, request.truth)


REPEATS = 3
WARM_UP_STEPS = 40
"""Steps left out of the latency figures (the first solves warm the caches)."""


def step_latencies(backend: object | None, seconds: float) -> np.ndarray:
    """Wall time of each control step of a real-time run after the warm-up.

    ``backend`` None is the oracle (no camera, answers at once).
    """
    default = VlmCaseConfig()
    config = replace(
        default,
        context=replace(default.context, backend="oracle", realtime=True),
        controller=replace(default.controller, name="case-mpc"),
    )
    run = compose_run(config, paper_scenario("town03", "N1", 40.0), backend=backend)  # type: ignore[arg-type]
    loop, controller = run.loop, run.controller
    controller.reset()
    latencies = []
    next_step = time.monotonic()
    try:
        while loop.time_s < seconds and not loop.done:
            start = time.perf_counter()
            observation, theta = loop.observe()
            loop.apply(controller.act(observation, theta))
            latencies.append(time.perf_counter() - start)
            next_step += config.loop.control_period_s
            time.sleep(max(0.0, next_step - time.monotonic()))
    finally:
        loop.close()
    return np.asarray(latencies[WARM_UP_STEPS:])


def classifier_times() -> dict[str, float]:
    """Median inference time per frame (ms) at the loop's size and at 720p."""
    backend = ClassifierBackend.load()
    rng = np.random.default_rng(0)
    out = {}
    for width, height in ((320, 180), (1280, 720)):
        image = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
        times = []
        for _ in range(200):
            start = time.perf_counter()
            backend.predict(image)
            times.append(time.perf_counter() - start)
        out[f"{width}x{height}_ms"] = 1e3 * float(np.median(times))
    return out


def run_wall_s(backend: str, town: str, condition: str, speed_kph: float) -> float:
    """Median wall time of a run (composition included) with ``backend`` as the context."""
    default = VlmCaseConfig()
    config = replace(
        default,
        context=replace(default.context, backend=backend),
        controller=replace(default.controller, name="case-mpc"),
    )
    times = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        compose_run(config, paper_scenario(town, condition, speed_kph)).drive()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main() -> None:
    """Measure and print."""
    # Alternate idle and busy runs so that a slow spell of a shared machine hits both.
    idle_runs, busy_runs = [], []
    for _ in range(REPEATS):
        idle_runs.append(step_latencies(None, 20.0))
        busy_runs.append(step_latencies(SleepyOracle(), 20.0))
    idle, busy = np.concatenate(idle_runs), np.concatenate(busy_runs)
    for name, values in (("idle (oracle)", idle), ("busy (1.5 s backend)", busy)):
        print(
            f"control step, {name:22s}: p50 {1e3 * np.median(values):6.2f} ms, "
            f"p99 {1e3 * np.percentile(values, 99):6.2f} ms over {len(values)} steps"
        )
    ratio = float(np.percentile(busy, 99) / np.percentile(idle, 99))
    print(f"p99 busy / idle: {ratio:.2f}")
    inference = classifier_times()
    print(
        "classifier per frame (one core): "
        + ", ".join(f"{k} {v:.2f}" for k, v in inference.items())
    )
    runs = {}
    for town, condition, speed_kph in (("town03", "C3", 40.0), ("town04", "N3", 90.0)):
        run_wall_s("oracle", town, condition, speed_kph)  # compile and cache first
        oracle = run_wall_s("oracle", town, condition, speed_kph)
        classifier = run_wall_s("classifier", town, condition, speed_kph)
        name = f"{town}-{condition}-{speed_kph:g}"
        runs[name] = {"oracle_s": oracle, "classifier_s": classifier}
        print(
            f"{name}, case-mpc, median of {REPEATS}: oracle {oracle:.2f} s, "
            f"classifier {classifier:.2f} s (+{100 * (classifier / oracle - 1):.0f} %)"
        )
    print(
        json.dumps(
            {
                "machine": platform.machine(),
                "step_p99_idle_ms": 1e3 * float(np.percentile(idle, 99)),
                "step_p99_busy_ms": 1e3 * float(np.percentile(busy, 99)),
                "p99_ratio": ratio,
                **inference,
                "runs": runs,
            }
        )
    )


if __name__ == "__main__":
    main()
