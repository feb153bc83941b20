"""The one place a run is composed: a resolved configuration and a scenario in, a run out.

The command line, the Gymnasium environment, the benchmarks and the experiment sweeps all
build their runs here, so whatever the configuration says (envelope, vehicle, loop,
controller and its solver) is what every part of the run uses, and what the run saves.

    run = compose_run(config, scenario, seed=1)   # the loop and the controller it names
    result = run.drive()                          # until the run is done
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends import ContextBackend
from vlm_case.control.base import Controller
from vlm_case.control.registry import build_controller
from vlm_case.loop.closed_loop import ClosedLoop
from vlm_case.loop.result import EpisodeResult
from vlm_case.sim.lead import LeadSpec
from vlm_case.sim.route import Route, load_route
from vlm_case.sim.scenario import Scenario
from vlm_case.validation import InvalidInputError


@dataclass(frozen=True)
class ComposedRun:
    """A run ready to drive: the world and the controller that drives it."""

    loop: ClosedLoop
    controller: Controller

    def drive(self) -> EpisodeResult:
        """Step the loop with the controller until it is done; the finished run's result.

        With ``context.realtime`` the steps are paced on the wall clock (one control period
        each), as on a vehicle; otherwise they run as fast as they compute.
        """
        loop, controller = self.loop, self.controller
        controller.reset()
        period = loop.config.loop.control_period_s
        realtime = loop.config.context.realtime
        next_step = time.monotonic()
        try:
            while not loop.done:
                observation, theta = loop.observe()
                loop.apply(controller.act(observation, theta))
                if realtime:
                    next_step += period
                    time.sleep(max(0.0, next_step - time.monotonic()))
        finally:
            loop.close()
        return loop.result(controller.name)


class HasSpeeds(Protocol):
    """What a speed check reads: a scenario, or its description before it is built."""

    @property
    def scenario_id(self) -> str: ...

    @property
    def target_speed_mps(self) -> float: ...

    @property
    def lead(self) -> LeadSpec | None: ...


def check_speeds(scenario: HasSpeeds, config: VlmCaseConfig) -> None:
    """Reject a scenario whose ego target or lead speed the vehicle cannot reach.

    Raises:
        InvalidInputError: a speed beyond ``config.vehicle.top_speed_mps``.
    """
    top = config.vehicle.top_speed_mps
    speeds = {"target speed": scenario.target_speed_mps}
    if scenario.lead is not None:
        speeds["lead speed"] = scenario.lead.speed_mps
    for what, speed in speeds.items():
        if speed > top:
            raise InvalidInputError(
                f"{scenario.scenario_id}: {what} {3.6 * speed:.4g} km/h is beyond the "
                f"vehicle's top speed ({3.6 * top:.4g} km/h, vehicle.top_speed_mps)"
            )


def compose_loop(
    config: VlmCaseConfig,
    scenario: Scenario,
    *,
    seed: int = 0,
    route: Route | None = None,
    backend: ContextBackend | None = None,
) -> ClosedLoop:
    """The world of one run without a controller (an agent acts, as in the Gymnasium env).

    Args:
        config: the resolved configuration.
        scenario: town, condition, speeds and lead.
        seed: seeds the initial jitter and the sensor noise.
        route: the course (the scenario's town by default).
        backend: a context backend of your own instead of the one ``config.context`` names.
    """
    check_speeds(scenario, config)
    course = route if route is not None else load_route(scenario.town)
    return ClosedLoop(scenario, seed=seed, config=config, backend=backend, route=course)


def compose_run(
    config: VlmCaseConfig,
    scenario: Scenario,
    *,
    seed: int = 0,
    route: Route | None = None,
    backend: ContextBackend | None = None,
    controller: Controller | None = None,
) -> ComposedRun:
    """A run of ``scenario`` as ``config`` describes it (see :func:`compose_loop`).

    Args:
        controller: a controller of your own instead of the one ``config.controller`` names
            (it then drives with whatever it was built with; the loop still uses ``config``).
    """
    loop = compose_loop(config, scenario, seed=seed, route=route, backend=backend)
    driver = controller
    if driver is None:
        period = config.loop.control_period_s
        driver = build_controller(
            config.controller, config.envelope, config.vehicle, period, loop.route
        )
    return ComposedRun(loop, driver)


def run_episode(
    scenario: Scenario,
    controller: Controller | None = None,
    *,
    config: VlmCaseConfig | None = None,
    seed: int = 0,
    route: Route | None = None,
    backend: ContextBackend | None = None,
) -> EpisodeResult:
    """Compose and drive one run (the defaults of SPEC where ``config`` is omitted)."""
    resolved = config if config is not None else VlmCaseConfig()
    return compose_run(
        resolved,
        scenario,
        seed=seed,
        route=route,
        backend=backend,
        controller=controller,
    ).drive()
