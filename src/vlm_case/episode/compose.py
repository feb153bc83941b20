"""The one place a run is composed: a resolved configuration and a scenario in, a run out.

The command line, the Gymnasium environment, the benchmarks and the experiment sweeps all
build their runs here, so whatever the configuration says (envelope, vehicle, loop,
controller and its solver) is what every part of the run uses, and what the run saves.
Composition builds the world (:func:`build_world`: course, plant, lead) and the perception
side (:func:`build_perception`: backend, runner, camera, friction estimate); the loop
(:class:`vlm_case.loop.closed_loop.ClosedLoop`) only steps them.

    run = compose_run(config, scenario, seed=1)   # the loop and the controller it names
    result = run.drive()                          # until the run is done
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.constants import KPH
from vlm_case.context.backends.base import ContextBackend
from vlm_case.context.backends.registry import make_backend
from vlm_case.context.runner import ContextRunner
from vlm_case.control.base import Controller
from vlm_case.control.registry import build_controller
from vlm_case.episode.result import EpisodeResult
from vlm_case.estimation.friction import FrictionEstimator
from vlm_case.loop.closed_loop import ClosedLoop
from vlm_case.loop.perception import Perception
from vlm_case.loop.world import World
from vlm_case.sim.camera.feed import CameraFeed
from vlm_case.sim.lead import LeadSpec, LeadVehicle
from vlm_case.sim.plant import Plant
from vlm_case.sim.route import Route, load_route
from vlm_case.sim.scenario import Scenario
from vlm_case.validation import InvalidInputError, check_seeds
from vlm_case.vehicle.state import initial_state


class HasSpeeds(Protocol):
    """What a speed check reads: a scenario, or its description before it is built."""

    @property
    def scenario_id(self) -> str: ...

    @property
    def target_speed_mps(self) -> float: ...

    @property
    def lead(self) -> LeadSpec | None: ...


MIN_SPEED_KPH = 5.0
"""The slowest ego target or lead speed a run accepts. A run lasts its route at its speed
(and times out at ``loop.timeout_factor`` times that): a 350 m route at 0.1 km/h would be
3.5 simulated hours, 250,000 control steps, for a question no scenario asks."""


def check_speeds(scenario: HasSpeeds, config: VlmCaseConfig) -> None:
    """Reject a scenario whose ego target or lead speed the vehicle cannot reach, or that is
    below :data:`MIN_SPEED_KPH`.

    Raises:
        InvalidInputError: a speed beyond ``config.vehicle.top_speed_mps`` or below the
            minimum.
    """
    top = config.vehicle.top_speed_mps
    speeds = {"target speed": scenario.target_speed_mps}
    if scenario.lead is not None:
        speeds["lead speed"] = scenario.lead.speed_mps
    for what, speed in speeds.items():
        if speed < MIN_SPEED_KPH * KPH:
            raise InvalidInputError(
                f"{scenario.scenario_id}: {what} {3.6 * speed:.4g} km/h is below the "
                f"{MIN_SPEED_KPH:g} km/h a run accepts (slower runs would last hours)"
            )
        if speed > top:
            raise InvalidInputError(
                f"{scenario.scenario_id}: {what} {3.6 * speed:.4g} km/h is beyond the "
                f"vehicle's top speed ({3.6 * top:.4g} km/h, vehicle.top_speed_mps)"
            )


def build_world(
    config: VlmCaseConfig, scenario: Scenario, route: Route, rng: np.random.Generator
) -> World:
    """Both vehicles at rest on the run-up, the lead ahead by the start gap.

    The ego starts at ``loop.start_s_m`` on the lane centre offset by the seed's jitter; the
    lead ``loop.start_gap_m`` ahead, bumper to bumper, with the seed's spacing jitter (at
    least 5 m), and brakes (if it does) at its fraction of the route. The jitter is drawn
    from ``rng`` in that order, before any sensor noise.
    """
    settings, vehicle = config.loop, config.vehicle
    plant = Plant(vehicle, dt_s=settings.plant_dt_s, period_s=settings.control_period_s)
    start_s = settings.start_s_m
    offset = float(rng.normal(0.0, settings.offset_jitter_m))
    x0, y0 = route.position_at(start_s)
    heading0 = float(route.heading_at(start_s))
    plant.reset(
        initial_state(
            vehicle,
            x_m=float(x0) - offset * math.sin(heading0),
            y_m=float(y0) + offset * math.cos(heading0),
            yaw_rad=heading0,
        )
    )
    lead = None
    half_lengths = 0.5 * vehicle.length_m
    if scenario.lead is not None:
        half_lengths += 0.5 * scenario.lead.length_m
        jitter = float(rng.normal(0.0, settings.spacing_jitter_m))
        spacing = max(5.0, settings.start_gap_m + jitter)
        brake_at = route.route_start_s_m + scenario.lead.brake_trigger_fraction * route.length_m
        lead = LeadVehicle(
            scenario.lead,
            start_s + spacing + half_lengths,
            brake_at,
            friction=scenario.friction.at,
        )
    return World(scenario, route, plant, lead, start_s, half_lengths)


def build_perception(
    config: VlmCaseConfig,
    scenario: Scenario,
    route: Route,
    seed: int,
    backend: ContextBackend | None = None,
) -> Perception:
    """The backend ``context.backend`` names (or ``backend``), its runner, the front camera
    if the backend reads images, and the friction estimate if it is enabled."""
    context = config.context
    chosen = backend if backend is not None else make_backend(context, seed)
    size = chosen.image_size
    camera = CameraFeed(scenario, route, size, seed, chosen.name) if size is not None else None
    runner = ContextRunner(chosen, context, config.mapping, seed)
    estimator = None
    if context.friction_estimate.enabled:
        guard = context.safeguard
        hold = guard.relax_confirmations * context.period_s if guard.enabled else 0.0
        estimator = FrictionEstimator(context.friction_estimate, config.vehicle, hold, seed)
    return Perception(
        runner,
        config.mapping,
        period_s=config.loop.control_period_s,
        lookahead_m=context.oracle_lookahead_m,
        camera=camera,
        estimator=estimator,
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

    Raises:
        InvalidInputError: a speed the vehicle cannot reach, or a seed outside 0..2**63 - 1.
    """
    check_seeds("seed", (seed,))
    check_speeds(scenario, config)
    course = route if route is not None else load_route(scenario.town)
    perception = build_perception(config, scenario, course, seed, backend)
    rng = np.random.default_rng(seed)
    world = build_world(config, scenario, course, rng)
    return ClosedLoop(world, perception, config.loop, config.vehicle, config.envelope, rng)


@dataclass(frozen=True)
class ComposedRun:
    """A run ready to drive: the loop, the controller that drives it, and what it was
    composed from."""

    loop: ClosedLoop
    controller: Controller
    config: VlmCaseConfig
    seed: int

    def drive(self) -> EpisodeResult:
        """Step the loop with the controller until it is done; the finished run's result.

        With ``context.realtime`` the steps are paced on the wall clock (one control period
        each), as on a vehicle; otherwise they run as fast as they compute.
        """
        loop, controller = self.loop, self.controller
        controller.reset()
        period = self.config.loop.control_period_s
        realtime = self.config.context.realtime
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
        return EpisodeResult.of(loop, self.config, controller.name, self.seed)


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
            config.controller, config.envelope, config.vehicle, period, loop.world.route
        )
    return ComposedRun(loop, driver, config, seed)


def run_episode(
    scenario: Scenario,
    controller: Controller | None = None,
    *,
    config: VlmCaseConfig | None = None,
    seed: int = 0,
    route: Route | None = None,
    backend: ContextBackend | None = None,
) -> EpisodeResult:
    """Compose and drive one run (the default configuration where ``config`` is omitted)."""
    resolved = config if config is not None else VlmCaseConfig()
    return compose_run(
        resolved,
        scenario,
        seed=seed,
        route=route,
        backend=backend,
        controller=controller,
    ).drive()
