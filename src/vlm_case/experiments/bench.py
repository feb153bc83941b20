"""``vlm-case bench mpc``: one recorded closed-loop episode replayed through every solver mode.

1. Record: VLM-CASE-MPC (fatrop) drives Town04 at 90 km/h on snow behind a lead that brakes
   to a stop (C3); every observation and theta it received is kept.
2. Replay: a fresh controller per solver mode acts on the same observations in order (warm
   starting from its own previous solutions), timed on this one process. Each mode runs
   with its defaults; the IPOPT reference runs to convergence (200 iterations, no backup).
3. Report per mode: solve time median / p95 / p99 / max, iterations, fallbacks, and the
   largest difference of its actions from the IPOPT reference's.
"""

from __future__ import annotations

import platform
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.control.base import ControlOutput, Observation
from vlm_case.control.mpc.config import SolverKind
from vlm_case.control.mpc.controller import MpcController
from vlm_case.control.registry import build_controller
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.episode.compose import compose_run
from vlm_case.scenarios.catalogue import paper_scenario

_NO_ROUTE: Any = None
"""The MPC reads the road from its observations, not from a route."""


class _Recorder:
    """Passes a controller through, keeping what it was asked."""

    def __init__(self, inner: MpcController) -> None:
        self.inner = inner
        self.name = inner.name
        self.steps: list[tuple[Observation, EnvelopeParameters]] = []

    def reset(self) -> None:
        self.inner.reset()
        self.steps.clear()

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        self.steps.append((observation, theta))
        return self.inner.act(observation, theta)


@dataclass(frozen=True)
class SolverReport:
    """Timing and agreement of one solver mode over the replay."""

    solver: str
    steps: int
    median_ms: float
    p95_ms: float
    p99_ms: float
    max_ms: float
    median_iterations: float
    max_iterations: int
    fallbacks: int
    max_accel_diff_mps2: float
    max_steer_diff_rad: float
    max_accel_diff_both_solved_mps2: float
    compiled: bool

    def to_json(self) -> dict[str, Any]:
        """Plain values for ``--json``."""
        return dict(self.__dict__)


def _with_solver(config: VlmCaseConfig, solver: SolverKind) -> VlmCaseConfig:
    """``config`` driving CASE-MPC with ``solver`` (IPOPT as the converged reference)."""
    mpc = replace(config.controller.mpc, solver=solver)
    if solver is SolverKind.IPOPT:
        # The reference: run to convergence, on its own.
        mpc = replace(mpc, max_iterations=200, rti_backup=False)
    return replace(config, controller=replace(config.controller, name="case-mpc", mpc=mpc))


def _mpc(config: VlmCaseConfig) -> MpcController:
    """The MPC ``config`` names (it needs no course)."""
    controller = build_controller(
        config.controller, config.envelope, config.vehicle, config.loop.control_period_s, _NO_ROUTE
    )
    assert isinstance(controller, MpcController)
    return controller


def record_episode(
    config: VlmCaseConfig,
    town: str = "town04",
    condition: str = "C3",
    speed_kph: float = 90.0,
) -> list[tuple[Observation, EnvelopeParameters]]:
    """The observations of one closed-loop CASE-MPC (fatrop) run."""
    recording = _with_solver(config, SolverKind.FATROP)
    scenario = paper_scenario(town, condition, speed_kph, recording.road)
    inner = _mpc(recording)
    recorder = _Recorder(inner)
    compose_run(recording, scenario, controller=recorder).drive()
    return list(recorder.steps)


def replay(
    config: VlmCaseConfig, steps: list[tuple[Observation, EnvelopeParameters]], solver: SolverKind
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Solve times (s), iterations, fallback flags, actions of one mode; compiled or not."""
    mode = _with_solver(config, solver)
    controller = _mpc(mode)
    times, iterations, fallbacks, actions = [], [], [], []
    for observation, theta in steps:
        start = time.perf_counter()
        output = controller.act(observation, theta)
        times.append(time.perf_counter() - start)
        iterations.append(output.diagnostics.iterations)
        fallbacks.append(output.diagnostics.fallback)
        actions.append((output.accel_mps2, output.steer_rad))
    compiled = controller.compiled
    return np.array(times), np.array(iterations), np.array(fallbacks), np.array(actions), compiled


def benchmark_solvers(
    config: VlmCaseConfig | None = None,
    steps: list[tuple[Observation, EnvelopeParameters]] | None = None,
) -> dict[str, Any]:
    """Replay the recorded episode through every solver mode (see module docstring).

    Args:
        config: the configuration whose MPC settings are timed (the defaults if omitted).
        steps: observations to replay (recorded here if omitted).
    """
    resolved = config if config is not None else VlmCaseConfig()
    recorded = steps if steps is not None else record_episode(resolved)
    modes = (SolverKind.IPOPT, SolverKind.FATROP, SolverKind.RTI)
    results = {kind: replay(resolved, recorded, kind) for kind in modes}
    reference = results[SolverKind.IPOPT][3]
    reference_ok = ~results[SolverKind.IPOPT][2]
    reports = []
    for kind, (times, iterations, fallbacks, actions, compiled) in results.items():
        ms = 1e3 * times
        difference = np.abs(actions - reference)
        both = reference_ok & ~fallbacks
        reports.append(
            SolverReport(
                solver=str(kind),
                steps=len(times),
                median_ms=float(np.median(ms)),
                p95_ms=float(np.percentile(ms, 95)),
                p99_ms=float(np.percentile(ms, 99)),
                max_ms=float(ms.max()),
                median_iterations=float(np.median(iterations)),
                max_iterations=int(iterations.max()),
                fallbacks=int(fallbacks.sum()),
                max_accel_diff_mps2=float(difference[:, 0].max()),
                max_steer_diff_rad=float(difference[:, 1].max()),
                max_accel_diff_both_solved_mps2=float(difference[both, 0].max(initial=0.0)),
                compiled=compiled,
            )
        )
    ipopt = reports[0]
    return {
        "episode": "town04-C3-90, case-mpc",
        "machine": f"{platform.machine()} {platform.processor()}".strip(),
        "solvers": [report.to_json() for report in reports],
        "ratios_to_ipopt": {
            report.solver: {
                "median": report.median_ms / ipopt.median_ms,
                "p99": report.p99_ms / ipopt.p99_ms,
            }
            for report in reports
        },
    }
