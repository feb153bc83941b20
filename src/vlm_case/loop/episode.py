"""One closed-loop run: plant at 1 kHz, controller at 20 Hz, context every 2 s, one outcome.

The simulator clock drives everything, so a run is the same for a seed on any machine. Each
control period the loop reads the context source (refreshed every ``context_period_s``),
maps it to theta, builds the observation (with the seed's sensor noise), asks the controller
for an action, checks it, advances the plant and the lead, and applies the termination rules:

    context = source.context_at(t)          theta = to_parameters(context)
    output = controller.act(observation, theta)
    plant.advance(output.steer_rad, output.accel_mps2, mu_true(s))
    outcome = classify_step(...)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.mapping import MappingConfig, most_conservative_parameters, to_parameters
from vlm_case.context.sources import ContextSource, OracleContextSource
from vlm_case.control.base import Controller, ControlOutput, Observation
from vlm_case.envelope.friction_circle import friction_usage, lateral_accel_mps2
from vlm_case.envelope.lateral import clearances_m
from vlm_case.envelope.params import EnvelopeConfig
from vlm_case.loop.metrics import RunMetrics, compute_metrics, time_to_collision_s
from vlm_case.loop.outcome import Outcome, StepFacts, classify_step
from vlm_case.sim.lead import LeadVehicle
from vlm_case.sim.plant import Plant
from vlm_case.sim.route import Route, load_route
from vlm_case.sim.scenario import Scenario
from vlm_case.sim.vehicle import VehicleParameters, initial_state
from vlm_case.validation import require_non_negative, require_positive

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class EpisodeConfig:
    """How a run is simulated (SPEC §5).

    Attributes:
        control_period_s: controller period (20 Hz).
        plant_dt_s: RK4 step of the plant (1 kHz).
        context_period_s: how often the context is refreshed.
        start_s_m: where the ego starts on the run-up (at rest, lane centre).
        start_gap_m: initial bumper-to-bumper spacing to the lead.
        preview_horizon_m: how far ahead the observation previews the lane curvature.
        preview_step_m: spacing of the preview samples.
        timeout_factor: a run times out after this many times the route time at target speed
            (plus 30 s).
        offset_jitter_m: std of the initial lateral offset (per seed).
        spacing_jitter_m: std of the initial spacing to the lead (per seed).
        gap_noise_m, offset_noise_m, heading_noise_rad, speed_noise_mps: sensor noise stds.
    """

    control_period_s: float = 0.05
    plant_dt_s: float = 0.001
    context_period_s: float = 2.0
    start_s_m: float = 10.0
    start_gap_m: float = 30.0
    preview_horizon_m: float = 150.0
    preview_step_m: float = 5.0
    timeout_factor: float = 3.0
    offset_jitter_m: float = 0.05
    spacing_jitter_m: float = 1.0
    gap_noise_m: float = 0.1
    offset_noise_m: float = 0.01
    heading_noise_rad: float = 0.002
    speed_noise_mps: float = 0.05

    def __post_init__(self) -> None:
        for name in ("control_period_s", "plant_dt_s", "context_period_s", "preview_horizon_m",
                     "preview_step_m", "timeout_factor"):
            require_positive(name, getattr(self, name))
        for name in ("start_s_m", "start_gap_m", "offset_jitter_m", "spacing_jitter_m",
                     "gap_noise_m", "offset_noise_m", "heading_noise_rad", "speed_noise_mps"):
            require_non_negative(name, getattr(self, name))


@dataclass(frozen=True)
class EpisodeResult:
    """A finished run: its outcome, metrics and per-step log.

    Attributes:
        scenario: what was driven.
        controller: the controller's name.
        context_source: the context source's name.
        seed: the run's seed.
        outcome: the one outcome label.
        reason: a sentence on why the run ended.
        metrics: the run's metrics.
        log: per-step columns (arrays of equal length).
    """

    scenario: Scenario
    controller: str
    context_source: str
    seed: int
    outcome: Outcome
    reason: str
    metrics: RunMetrics
    log: dict[str, FloatArray] = field(repr=False)

    def summary(self) -> dict[str, Any]:
        """The run summary (what ``summary.json`` holds)."""
        return {
            "scenario_id": self.scenario.scenario_id,
            "town": self.scenario.town,
            "condition": self.scenario.condition_id,
            "group": str(self.scenario.group),
            "target_speed_mps": self.scenario.target_speed_mps,
            "lead_speed_mps": None if self.scenario.lead is None else self.scenario.lead.speed_mps,
            "controller": self.controller,
            "context_source": self.context_source,
            "seed": self.seed,
            "outcome": str(self.outcome),
            "reason": self.reason,
            **self.metrics.to_json(),
        }


LOG_COLUMNS = (
    "time_s", "s_m", "x_m", "y_m", "yaw_rad", "lateral_offset_m", "heading_error_rad",
    "speed_mps", "gap_m", "relative_speed_mps", "ttc_s", "mu_true", "mu_used", "o_f_used",
    "accel_cmd_mps2", "steer_cmd_rad", "accel_applied_mps2", "steer_applied_rad",
    "friction_usage", "footprint_clearance_m", "lead_s_m", "lead_speed_mps",
    "solve_time_s", "iterations", "slack_used", "fallback",
)
"""Columns of the per-step log, in order."""


class _Recorder:
    def __init__(self) -> None:
        self.rows: dict[str, list[float]] = {name: [] for name in LOG_COLUMNS}

    def add(self, **values: float) -> None:
        for name in LOG_COLUMNS:
            self.rows[name].append(float(values[name]))

    def arrays(self) -> dict[str, FloatArray]:
        return {name: np.asarray(values, dtype=np.float64) for name, values in self.rows.items()}


def _action_problem(output: ControlOutput, vehicle: VehicleParameters) -> str:
    """Why an action cannot be applied ("" if it can)."""
    accel, steer = output.accel_mps2, output.steer_rad
    if not (isinstance(accel, int | float) and isinstance(steer, int | float)):
        return "action is not a pair of numbers"
    if not (math.isfinite(accel) and math.isfinite(steer)):
        return f"action is not finite (a = {accel}, delta = {steer})"
    if not -vehicle.brake_max_mps2 - 1e-9 <= accel <= vehicle.accel_max_mps2 + 1e-9:
        return f"accel_mps2 {accel:.3f} outside [{-vehicle.brake_max_mps2}, {vehicle.accel_max_mps2}]"
    if abs(steer) > vehicle.steer_max_rad + 1e-9:
        return f"steer_rad {steer:.3f} outside +-{vehicle.steer_max_rad}"
    return ""


def run_episode(
    scenario: Scenario,
    controller: Controller,
    *,
    seed: int = 0,
    config: EpisodeConfig | None = None,
    vehicle: VehicleParameters | None = None,
    envelope: EnvelopeConfig | None = None,
    mapping: MappingConfig | None = None,
    context_source: ContextSource | None = None,
    route: Route | None = None,
) -> EpisodeResult:
    """Drive one scenario with one controller until an outcome (see module docstring).

    Args:
        scenario: town, condition, speeds and lead.
        controller: anything implementing :class:`~vlm_case.control.base.Controller`.
        seed: seeds the initial jitter and the sensor noise.
        config: loop settings; the defaults of SPEC §5 when omitted.
        vehicle: the ego's parameters.
        envelope: envelope parameters (standstill gap, footprint, friction margin).
        mapping: the context-to-theta tables.
        context_source: where the context comes from (the oracle by default).
        route: the course (the scenario's town by default).
    """
    settings = config if config is not None else EpisodeConfig()
    vehicle_parameters = vehicle if vehicle is not None else VehicleParameters()
    envelope_config = envelope if envelope is not None else EnvelopeConfig()
    tables = mapping if mapping is not None else MappingConfig()
    source = context_source if context_source is not None else OracleContextSource(scenario.context)
    course = route if route is not None else load_route(scenario.town)
    rng = np.random.default_rng(seed)

    # 1. Both vehicles at rest on the run-up; the lead starts ahead by the start gap.
    plant = Plant(vehicle_parameters, dt_s=settings.plant_dt_s, period_s=settings.control_period_s)
    start_s = settings.start_s_m
    offset = float(rng.normal(0.0, settings.offset_jitter_m))
    x0, y0 = course.position_at(start_s)
    heading0 = float(course.heading_at(start_s))
    plant.reset(
        initial_state(
            vehicle_parameters,
            x_m=float(x0) - offset * math.sin(heading0),
            y_m=float(y0) + offset * math.cos(heading0),
            yaw_rad=heading0,
        )
    )
    lead: LeadVehicle | None = None
    half_lengths = 0.5 * vehicle_parameters.length_m
    if scenario.lead is not None:
        half_lengths += 0.5 * scenario.lead.length_m
        spacing = max(5.0, settings.start_gap_m + float(rng.normal(0.0, settings.spacing_jitter_m)))
        brake_at = course.route_start_s_m + scenario.lead.brake_trigger_fraction * course.length_m
        lead = LeadVehicle(scenario.lead, start_s + spacing + half_lengths, brake_at)

    nominal_time = (course.route_end_s_m - start_s) / scenario.target_speed_mps
    max_time = settings.timeout_factor * nominal_time + 30.0
    preview_offsets = np.arange(0.0, settings.preview_horizon_m + 1e-9, settings.preview_step_m)
    theta = most_conservative_parameters(tables)
    next_context_time = 0.0
    recorder = _Recorder()
    controller.reset()
    s_now, time_s = start_s, 0.0
    outcome: Outcome | None = None
    reason = ""

    while outcome is None:
        # 2. Context on the simulator clock (the oracle answers at once; others may not).
        if time_s >= next_context_time - 1e-9:
            context = source.context_at(time_s)
            if context is not None:
                theta = to_parameters(context, tables)
            next_context_time += settings.context_period_s
        # 3. Observe: lane-frame pose, lead, preview, with the seed's sensor noise.
        state = plant.state
        pose = course.project(state.x_m, state.y_m, state.yaw_rad, s_hint_m=s_now)
        s_now = pose.s_m
        lane_width = float(course.lane_width_at(s_now))
        gap = math.inf if lead is None else lead.s_m - s_now - half_lengths
        lead_speed = 0.0 if lead is None else lead.speed_mps
        observation = Observation(
            time_s=time_s,
            s_m=s_now,
            lateral_offset_m=pose.lateral_offset_m + float(rng.normal(0, settings.offset_noise_m)),
            heading_error_rad=pose.heading_error_rad
            + float(rng.normal(0, settings.heading_noise_rad)),
            speed_mps=max(0.0, state.speed_mps + float(rng.normal(0, settings.speed_noise_mps))),
            accel_mps2=state.accel_actual_mps2,
            steer_rad=state.steer_rad,
            x_m=state.x_m,
            y_m=state.y_m,
            yaw_rad=state.yaw_rad,
            lane_width_m=lane_width,
            preview_s_m=s_now + preview_offsets,
            preview_curvature_1pm=course.curvature_at(s_now + preview_offsets),
            target_speed_mps=scenario.target_speed_mps,
            lead_valid=lead is not None,
            gap_m=max(0.0, gap + float(rng.normal(0, settings.gap_noise_m))) if lead else math.inf,
            lead_speed_mps=lead_speed,
        )
        # 4. Decide; a bad action is never integrated.
        output = controller.act(observation, theta)
        problem = _action_problem(output, vehicle_parameters)
        mu_true = scenario.friction.at(s_now)
        left, right = clearances_m(
            pose.lateral_offset_m, pose.heading_error_rad, lane_width, envelope_config
        )
        lat_accel = lateral_accel_mps2(state.speed_mps, state.steer_rad, envelope_config)
        recorder.add(
            time_s=time_s, s_m=s_now, x_m=state.x_m, y_m=state.y_m, yaw_rad=state.yaw_rad,
            lateral_offset_m=pose.lateral_offset_m, heading_error_rad=pose.heading_error_rad,
            speed_mps=state.speed_mps, gap_m=gap, relative_speed_mps=lead_speed - state.speed_mps,
            ttc_s=float(time_to_collision_s(np.asarray(gap), np.asarray(state.speed_mps - lead_speed))),
            mu_true=mu_true, mu_used=theta.friction_coeff, o_f_used=theta.observability,
            accel_cmd_mps2=output.accel_mps2 if not problem else math.nan,
            steer_cmd_rad=output.steer_rad if not problem else math.nan,
            accel_applied_mps2=state.accel_actual_mps2, steer_applied_rad=state.steer_rad,
            friction_usage=float(friction_usage(state.accel_actual_mps2, lat_accel, mu_true,
                                                envelope_config)),
            footprint_clearance_m=float(min(left, right)),
            lead_s_m=math.nan if lead is None else lead.s_m, lead_speed_mps=lead_speed,
            solve_time_s=output.diagnostics.solve_time_s,
            iterations=output.diagnostics.iterations,
            slack_used=output.diagnostics.slack_used,
            fallback=float(output.diagnostics.fallback),
        )
        if problem:
            outcome, reason = Outcome.CONTROLLER_FAULT, f"controller fault: {problem}"
            break
        outcome = classify_step(
            StepFacts(
                footprint_clearance_m=float(min(left, right)),
                heading_error_rad=pose.heading_error_rad,
                gap_m=gap,
                ego_speed_mps=state.speed_mps,
                lead_speed_mps=lead_speed,
                lead_stopping=lead is not None and lead.braking,
                route_completed=s_now >= course.route_end_s_m,
            ),
            envelope_config.standstill_gap_m,
        )
        if outcome is not None:
            reason = f"{outcome} at s = {s_now - course.route_start_s_m:.1f} m of the route"
            break
        if time_s >= max_time:
            outcome, reason = Outcome.TIMEOUT, f"no outcome after {max_time:.0f} s"
            break
        # 5. Advance the world by one control period.
        plant.advance(output.steer_rad, output.accel_mps2, mu_true)
        if lead is not None:
            lead.advance(settings.control_period_s)
        time_s += settings.control_period_s

    log = recorder.arrays()
    metrics = compute_metrics(log, log_lane_width(course, log["s_m"]), vehicle_parameters.width_m)
    return EpisodeResult(
        scenario=scenario,
        controller=controller.name,
        context_source=source.name,
        seed=seed,
        outcome=outcome,
        reason=reason,
        metrics=metrics,
        log=log,
    )


def log_lane_width(course: Route, s_m: FloatArray) -> FloatArray:
    """Lane width along a logged path."""
    return np.asarray(course.lane_width_at(s_m), dtype=np.float64)
