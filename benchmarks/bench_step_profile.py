"""Benchmark: where a closed-loop step's time goes, for the MPC and for the reference controller.

Drives Town04 N3 at 90 km/h (snow, the classifier reading the camera) once with CASE-MPC and
once with ``pure-pursuit+filter``, in this one process, with timers wrapped around the parts
of a step:

    observe            lane-frame pose, sensor noise, and the perception below
      camera frame     rendering the front camera for the context backend
      context          the asynchronous context runner (submit and collect)
      friction est.    the tyre-slip friction estimate and its fusion
    controller         the controller's act()
      problem inputs   MPC: initial state, stage curvatures, the curve-speed profile
      solve            MPC: the solver call(s) and reading their result
      fallback         MPC: the braking fallback through the safety filter
    apply              logging, the termination rules, the world's advance
      log + outcome    the step's log row and the facts the rules read
      plant + lead     the vehicle plant (RK4 at 1 kHz) and the lead

Times are inclusive (a parent contains its children) and are wall times of this process; the
timers add about a microsecond per call. The last line is JSON, with the ratio of the two runs'
wall times (the speed issue's target: CASE-MPC within 1.5x of ``pure-pursuit+filter``).

Run: ``python benchmarks/bench_step_profile.py [--solver rti|fatrop|ipopt]``.
"""

from __future__ import annotations

import argparse
import functools
import json
import platform
import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from vlm_case.config import VlmCaseConfig
from vlm_case.control.mpc.config import SolverKind
from vlm_case.episode.compose import compose_run
from vlm_case.scenarios.catalogue import paper_scenario

PHASES = (
    ("observe", 0),
    ("camera frame", 1),
    ("context", 1),
    ("friction est.", 1),
    ("controller", 0),
    ("problem inputs", 1),
    ("solve", 1),
    ("fallback", 1),
    ("apply", 0),
    ("log + outcome", 1),
    ("plant + lead", 1),
)


class PhaseTimer:
    """Accumulated wall time and call count per phase."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)

    def wrap(self, owner: Any, attribute: str, phase: str) -> None:
        """Time every call of ``owner.attribute`` under ``phase`` (skipped if it is absent)."""
        if owner is None or not hasattr(owner, attribute):
            return
        inner: Callable[..., Any] = getattr(owner, attribute)

        @functools.wraps(inner)
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds[phase] += time.perf_counter() - start
                self.calls[phase] += 1

        object.__setattr__(owner, attribute, timed)


def profiled_run(config: VlmCaseConfig, controller: str) -> tuple[float, int, PhaseTimer, str]:
    """Drive the case once with ``controller``: wall time, steps, phase times, outcome."""
    driving = replace(config, controller=replace(config.controller, name=controller))
    scenario = paper_scenario("town04", "N3", 90.0, driving.road)
    run = compose_run(driving, scenario)
    loop, driver, timer = run.loop, run.controller, PhaseTimer()
    perception = loop.perception
    timer.wrap(loop, "observe", "observe")
    timer.wrap(perception, "_frame", "camera frame")
    timer.wrap(perception.runner, "submit", "context")
    timer.wrap(perception.runner, "update", "context")
    timer.wrap(perception.estimator, "update", "friction est.")
    timer.wrap(perception.estimator, "fuse", "friction est.")
    timer.wrap(driver, "act", "controller")
    timer.wrap(driver, "problem_inputs", "problem inputs")
    timer.wrap(driver, "_solve", "solve")
    timer.wrap(driver, "_fallback", "fallback")
    timer.wrap(loop, "apply", "apply")
    timer.wrap(loop, "_record", "log + outcome")
    timer.wrap(loop.world, "advance", "plant + lead")
    start = time.perf_counter()
    result = run.drive()
    wall = time.perf_counter() - start
    return wall, timer.calls["controller"], timer, str(result.outcome)


def main() -> None:
    """Profile both runs, print the table and one JSON line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solver", choices=[str(kind) for kind in SolverKind], default=None)
    args = parser.parse_args()
    config = VlmCaseConfig()
    if args.solver is not None:
        mpc = replace(config.controller.mpc, solver=SolverKind(args.solver))
        config = replace(config, controller=replace(config.controller, mpc=mpc))
    # Warm the caches (the compiled problem, the classifier) before anything is timed.
    compose_run(config, paper_scenario("town04", "N3", 90.0, config.road)).loop.close()
    report: dict[str, Any] = {
        "machine": platform.machine(),
        "case": "town04-N3-90",
        "solver": str(config.controller.mpc.solver),
    }
    for controller in ("case-mpc", "pure-pursuit+filter"):
        wall, steps, timer, outcome = profiled_run(config, controller)
        print(f"{controller}: {wall:.2f} s wall for {steps} steps ({outcome})")
        print(f"  {'phase':20s} {'total s':>8s} {'ms/step':>8s} {'share':>6s}")
        phases = {}
        for phase, depth in PHASES:
            if phase not in timer.seconds:
                continue
            seconds = timer.seconds[phase]
            phases[phase] = seconds
            name = "  " * depth + phase
            share = 100.0 * seconds / wall
            print(f"  {name:20s} {seconds:8.3f} {1e3 * seconds / steps:8.3f} {share:5.1f}%")
        report[controller] = {"wall_s": wall, "steps": steps, "outcome": outcome, **phases}
    ratio = report["case-mpc"]["wall_s"] / report["pure-pursuit+filter"]["wall_s"]
    print(f"case-mpc / pure-pursuit+filter wall time: {ratio:.2f}x (target <= 1.5x)")
    report["wall_ratio"] = ratio
    print(json.dumps(report))


if __name__ == "__main__":
    main()
