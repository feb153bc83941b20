"""The world of one run, stepped one control period at a time (plant 1 kHz, control 20 Hz).

The simulator clock drives everything, so a run is the same for a seed on any machine. Each
control period the loop captures a camera frame for the context runner when one is due
(every ``context.period_s``; the backend reads it off the control step), takes the context
in force and maps it to theta, builds the observation (with the seed's sensor noise), and,
given the controller's action, checks it, records the step, applies the termination rules
and advances the plant and the lead:

    observation, theta = loop.observe()          # pose, frame -> runner -> context -> theta
    output = controller.act(observation, theta)
    outcome = loop.apply(output)                 # record, classify, plant.advance(...)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends import ContextBackend
from vlm_case.context.backends.registry import make_backend
from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.context.mapping import to_parameters
from vlm_case.context.runner import ContextRunner
from vlm_case.control.base import ControlOutput, Observation
from vlm_case.envelope.friction_circle import friction_usage, lateral_accel_mps2
from vlm_case.envelope.lateral import clearances_m
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.estimation.friction import FrictionEstimator
from vlm_case.loop.camera_feed import CameraFeed
from vlm_case.loop.log_schema import LogRecorder
from vlm_case.loop.metrics import compute_metrics, time_to_collision_s
from vlm_case.loop.outcome import (
    AT_REST_MPS,
    OVERRUN_OUTCOMES,
    Outcome,
    StepFacts,
    classify_step,
    paper_failure,
)
from vlm_case.loop.result import EpisodeResult
from vlm_case.sim.lead import LeadVehicle
from vlm_case.sim.plant import Plant
from vlm_case.sim.route import Route, load_route
from vlm_case.sim.scenario import Scenario
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import initial_state


def _action_problem(output: ControlOutput, vehicle: VehicleConfig) -> str:
    """Why an action cannot be applied ("" if it can)."""
    try:
        accel, steer = float(output.accel_mps2), float(output.steer_rad)
    except (TypeError, ValueError):
        return "action is not a pair of numbers"
    if not (math.isfinite(accel) and math.isfinite(steer)):
        return f"action is not finite (a = {accel}, delta = {steer})"
    if not -vehicle.brake_max_mps2 - 1e-9 <= accel <= vehicle.accel_max_mps2 + 1e-9:
        return (
            f"accel_mps2 {accel:.3f} outside [{-vehicle.brake_max_mps2}, {vehicle.accel_max_mps2}]"
        )
    if abs(steer) > vehicle.steer_max_rad + 1e-9:
        return f"steer_rad {steer:.3f} outside +-{vehicle.steer_max_rad}"
    return ""


@dataclass(frozen=True, slots=True)
class _Facts:
    """What one recorded step tells the rules and the world's advance."""

    step: StepFacts
    mu_true: float


class ClosedLoop:
    """The world of one run, stepped one control period at a time.

    ``observe()`` gives the controller's observation and the theta in force; ``apply()``
    checks an action, records the step, applies the termination rules and, if the run goes
    on, advances the plant and the lead. Build it with :func:`vlm_case.loop.compose.compose_run`
    (or ``compose_loop``), which the command line, the Gymnasium environment and the sweeps
    share.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int = 0,
        config: VlmCaseConfig | None = None,
        backend: ContextBackend | None = None,
        route: Route | None = None,
    ) -> None:
        self.scenario = scenario
        self.seed = seed
        self.config = config if config is not None else VlmCaseConfig()
        self.route = route if route is not None else load_route(scenario.town)
        # The perception pipeline: backend, asynchronous runner, camera when it needs one.
        chosen = backend if backend is not None else make_backend(self.config.context, seed)
        size = chosen.image_size
        self._camera = (
            CameraFeed(scenario, self.route, size, seed, chosen.name) if size is not None else None
        )
        self.runner = ContextRunner(chosen, self.config.context, self.config.mapping, seed)
        settings, vehicle = self.config.loop, self.config.vehicle
        self._rng = np.random.default_rng(seed)
        # 1. Both vehicles at rest on the run-up; the lead starts ahead by the start gap.
        self.plant = Plant(vehicle, dt_s=settings.plant_dt_s, period_s=settings.control_period_s)
        start_s = settings.start_s_m
        offset = float(self._rng.normal(0.0, settings.offset_jitter_m))
        x0, y0 = self.route.position_at(start_s)
        heading0 = float(self.route.heading_at(start_s))
        self.plant.reset(
            initial_state(
                vehicle,
                x_m=float(x0) - offset * math.sin(heading0),
                y_m=float(y0) + offset * math.cos(heading0),
                yaw_rad=heading0,
            )
        )
        self.lead: LeadVehicle | None = None
        self._half_lengths = 0.5 * vehicle.length_m
        if scenario.lead is not None:
            self._half_lengths += 0.5 * scenario.lead.length_m
            jitter = float(self._rng.normal(0.0, settings.spacing_jitter_m))
            spacing = max(5.0, settings.start_gap_m + jitter)
            brake_at = self.route.route_start_s_m + (
                scenario.lead.brake_trigger_fraction * self.route.length_m
            )
            self.lead = LeadVehicle(
                scenario.lead,
                start_s + spacing + self._half_lengths,
                brake_at,
                friction=scenario.friction.at,
            )
        nominal_time = (self.route.route_end_s_m - start_s) / scenario.target_speed_mps
        self.max_time_s = settings.timeout_factor * nominal_time + 30.0
        self._preview = np.arange(0.0, settings.preview_horizon_m + 1e-9, settings.preview_step_m)
        self.in_force = ContextInForce(
            self.runner.safeguard.context, math.inf, ContextStatus.WAITING
        )
        self.theta = to_parameters(self.in_force.context, self.config.mapping)
        self.mu_context = self.theta.friction_coeff
        # The friction estimate from the car's dynamics (opt-in), fused with the context.
        self.friction_estimator: FrictionEstimator | None = None
        estimate = self.config.context.friction_estimate
        if estimate.enabled:
            guard, period = self.config.context.safeguard, self.config.context.period_s
            hold = guard.relax_confirmations * period if guard.enabled else 0.0
            self.friction_estimator = FrictionEstimator(estimate, vehicle, hold, seed)
        self._previous_speed_mps = self.plant.state.speed_mps
        self._recorder = LogRecorder()
        self.time_s = 0.0
        self.s_m = start_s
        self.outcome: Outcome | None = None
        self.paper_outcome: Outcome | None = None
        self.reason = ""
        self._overrun_until_s: float | None = None
        self._pose = self.route.project(
            self.plant.state.x_m, self.plant.state.y_m, self.plant.state.yaw_rad, s_hint_m=start_s
        )

    @property
    def gap_m(self) -> float:
        """True bumper-to-bumper gap to the lead (inf without one)."""
        return math.inf if self.lead is None else self.lead.s_m - self.s_m - self._half_lengths

    def observe(self) -> tuple[Observation, EnvelopeParameters]:
        """The observation (with sensor noise) and the theta in force at this step."""
        settings, rng = self.config.loop, self._rng
        # 2. Lane-frame pose.
        state = self.plant.state
        self._pose = self.route.project(state.x_m, state.y_m, state.yaw_rad, s_hint_m=self.s_m)
        driven_m = self._pose.s_m - self.s_m
        self.s_m = self._pose.s_m
        # 3. The context: capture a frame when one is due (the backend reads it off this
        #    step), take the answer that is due, and map the context in force to theta.
        if self.runner.capture_due(self.time_s):
            lookahead = self.config.context.oracle_lookahead_m
            truth = self.scenario.truth_ahead(self.s_m, lookahead)
            self.runner.submit(self.time_s, self._frame(), truth)
        self.in_force = self.runner.update(self.time_s)
        self.theta = to_parameters(self.in_force.context, self.config.mapping)
        self.mu_context = self.theta.friction_coeff
        if self.friction_estimator is not None:
            # The tyres overrule the context's mu where they contradict it (less grip at
            # once, more grip after the safeguard's hold).
            self.friction_estimator.update(
                state, self._previous_speed_mps, settings.control_period_s, driven_m
            )
            fused = self.friction_estimator.fuse(self.mu_context, self.time_s)
            self.theta = replace(self.theta, friction_coeff=fused)
        self._previous_speed_mps = state.speed_mps
        gap = self.gap_m
        noisy_gap = max(0.0, gap + float(rng.normal(0, settings.gap_noise_m)))
        observation = Observation(
            time_s=self.time_s,
            s_m=self.s_m,
            lateral_offset_m=self._pose.lateral_offset_m
            + float(rng.normal(0, settings.offset_noise_m)),
            heading_error_rad=self._pose.heading_error_rad
            + float(rng.normal(0, settings.heading_noise_rad)),
            speed_mps=max(0.0, state.speed_mps + float(rng.normal(0, settings.speed_noise_mps))),
            accel_mps2=state.accel_actual_mps2,
            steer_rad=state.steer_rad,
            x_m=state.x_m,
            y_m=state.y_m,
            yaw_rad=state.yaw_rad,
            lane_width_m=float(self.route.lane_width_at(self.s_m)),
            preview_s_m=self.s_m + self._preview,
            preview_curvature_1pm=self.route.curvature_at(self.s_m + self._preview),
            target_speed_mps=self.scenario.target_speed_mps,
            lead_valid=self.lead is not None,
            gap_m=noisy_gap if self.lead is not None else math.inf,
            lead_speed_mps=0.0 if self.lead is None else self.lead.speed_mps,
            context=self.in_force,
        )
        return observation, self.theta

    def _frame(self) -> NDArray[np.uint8] | None:
        """The front camera now, if the backend reads images."""
        if self._camera is None:
            return None
        pose = self._pose
        lead = None if self.lead is None else self.lead.s_m
        return self._camera.frame(pose.s_m, pose.lateral_offset_m, pose.heading_error_rad, lead)

    def close(self) -> None:
        """Release the context worker and the camera."""
        self.runner.close()
        if self._camera is not None:
            self._camera.close()

    @property
    def done(self) -> bool:
        """Whether the run is over (an outcome, and no overrun still to drive)."""
        return self.outcome is not None and self._overrun_until_s is None

    def apply(self, output: ControlOutput) -> Outcome | None:
        """Record the step, apply the termination rules, and advance if the run goes on.

        Returns the outcome on the step it is decided, None otherwise. After a lane departure
        or a heading error the run goes on for its overrun (see :mod:`.outcome`) until the
        paper's rule fires; :attr:`done` says when nothing is left to drive.
        """
        if self.done:
            raise RuntimeError("the run has ended; build a new ClosedLoop")
        facts, problem = self._record(output)
        decided = None
        if problem:
            # 4. A bad action is never integrated: the run ends as a controller fault.
            decided = self._finish(Outcome.CONTROLLER_FAULT, f"controller fault: {problem}")
        elif self.outcome is None:
            decided = self._decide(facts)
        if self.outcome is not None:
            self._end_overrun_if_due(facts, controller_fault=bool(problem))
            if self._overrun_until_s is None:
                return decided  # nothing left to drive
        # 5. Advance the world by one control period.
        self.plant.advance(
            steer_rad=output.steer_rad, accel_mps2=output.accel_mps2, friction=facts.mu_true
        )
        if self.lead is not None:
            self.lead.advance(self.config.loop.control_period_s)
        self.time_s += self.config.loop.control_period_s
        return decided

    def _decide(self, facts: _Facts) -> Outcome | None:
        """The outcome this step decides (SPEC's rules, then the timeout), if any."""
        outcome = classify_step(facts.step, self.config.envelope.standstill_gap_m)
        if outcome is not None:
            where = self.s_m - self.route.route_start_s_m
            self._finish(outcome, f"{outcome} at s = {where:.1f} m of the route")
            if outcome in OVERRUN_OUTCOMES and self.config.loop.failure_overrun_s > 0.0:
                self._overrun_until_s = self.time_s + self.config.loop.failure_overrun_s
            return outcome
        if self.time_s >= self.max_time_s:
            return self._finish(Outcome.TIMEOUT, f"no outcome after {self.max_time_s:.0f} s")
        return None

    def _end_overrun_if_due(self, facts: _Facts, controller_fault: bool) -> None:
        """During an overrun: stop at the paper's failure, a stop, the route's end or time."""
        if self._overrun_until_s is None:
            return
        failure = paper_failure(facts.step)
        if failure is not None:
            self.paper_outcome = failure
        ended = (
            failure is not None
            or controller_fault
            or facts.step.ego_speed_mps < AT_REST_MPS
            or facts.step.route_completed
            or self.time_s >= self._overrun_until_s - 1e-9
        )
        if ended:
            self._overrun_until_s = None

    def _record(self, output: ControlOutput) -> tuple[_Facts, str]:
        """Log this step; the facts the rules read, and why the action is bad ("" if not)."""
        vehicle, envelope = self.config.vehicle, self.config.envelope
        state, pose = self.plant.state, self._pose
        problem = _action_problem(output, vehicle)
        mu_true = self.scenario.friction.at(self.s_m)
        lane_width = float(self.route.lane_width_at(self.s_m))
        left, right = clearances_m(
            pose.lateral_offset_m, pose.heading_error_rad, lane_width, envelope
        )
        clearance = float(min(left, right))
        gap = self.gap_m
        lead_speed = 0.0 if self.lead is None else self.lead.speed_mps
        closing = state.speed_mps - lead_speed
        lat_accel = lateral_accel_mps2(state.speed_mps, state.steer_rad, envelope)
        demand = float(friction_usage(state.accel_actual_mps2, lat_accel, mu_true, envelope))
        used = output.diagnostics.theta_used
        estimator = self.friction_estimator
        estimate = None if estimator is None else estimator.estimate
        events = "; ".join(
            f"frame {e.frame_id} {e.kind}: {e.detail}" for e in self.runner.drain_events()
        )
        lead_x, lead_y = math.nan, math.nan
        if self.lead is not None:
            lead_x, lead_y = (float(v) for v in self.route.position_at(self.lead.s_m))
        self._recorder.add(
            time_s=self.time_s,
            s_m=self.s_m,
            x_m=state.x_m,
            y_m=state.y_m,
            yaw_rad=state.yaw_rad,
            lateral_offset_m=pose.lateral_offset_m,
            heading_error_rad=pose.heading_error_rad,
            speed_mps=state.speed_mps,
            gap_m=gap,
            relative_speed_mps=-closing,
            ttc_s=float(time_to_collision_s(np.asarray(gap), np.asarray(closing))),
            mu_true=mu_true,
            context_event=events,
            context_in_force="/".join(self.in_force.context.to_json_dict().values()),
            context_age_s=self.in_force.age_s,
            context_status=str(self.in_force.status),
            mu_context=self.mu_context,
            mu_estimate=math.nan if estimate is None else estimate.mean,
            mu_estimate_low=math.nan if estimate is None else estimate.low,
            mu_estimate_high=math.nan if estimate is None else estimate.high,
            mu_loop=self.theta.friction_coeff,
            o_f_context=self.theta.observability,
            mu_used=math.nan if used is None else used.friction_coeff,
            o_f_used=math.nan if used is None else used.observability,
            accel_cmd_mps2=math.nan if problem else output.accel_mps2,
            steer_cmd_rad=math.nan if problem else output.steer_rad,
            accel_applied_mps2=state.accel_actual_mps2,
            steer_applied_rad=state.steer_rad,
            friction_usage=demand,
            grip_usage=demand * envelope.friction_margin,
            footprint_clearance_m=clearance,
            lane_width_m=lane_width,
            lead_s_m=math.nan if self.lead is None else self.lead.s_m,
            lead_x_m=lead_x,
            lead_y_m=lead_y,
            lead_speed_mps=lead_speed,
            lead_accel_mps2=0.0 if self.lead is None else self.lead.accel_mps2,
            solve_time_s=float(output.diagnostics.solve_time_s),
            iterations=int(output.diagnostics.iterations),
            slack_used=float(output.diagnostics.slack_used),
            fallback=bool(output.diagnostics.fallback),
            solver_status=output.diagnostics.status,
            after_outcome=self.outcome is not None,
        )
        step = StepFacts(
            footprint_clearance_m=clearance,
            heading_error_rad=pose.heading_error_rad,
            lateral_offset_m=pose.lateral_offset_m,
            lane_width_m=lane_width,
            gap_m=gap,
            ego_speed_mps=state.speed_mps,
            lead_speed_mps=lead_speed,
            lead_stopping=self.lead is not None and self.lead.braking,
            on_route=self.s_m >= self.route.route_start_s_m,
            route_completed=self.s_m >= self.route.route_end_s_m,
        )
        return _Facts(step, mu_true), problem

    def _finish(self, outcome: Outcome, reason: str) -> Outcome:
        self.outcome, self.reason = outcome, reason
        self.paper_outcome = outcome
        return outcome

    def result(self, controller_name: str) -> EpisodeResult:
        """The run's result once its outcome is decided (raises before).

        Called during a failure's overrun (the Gymnasium environment ends its episodes at
        the outcome), the log and the paper's count stop where the run stopped.
        """
        if self.outcome is None:
            raise RuntimeError("the run has not ended yet")
        log = self._recorder.arrays()
        lane_width = np.asarray(self.route.lane_width_at(log["s_m"]), dtype=np.float64)
        return EpisodeResult(
            scenario=self.scenario,
            config=self.config,
            controller=controller_name,
            context_backend=self.runner.backend.name,
            seed=self.seed,
            outcome=self.outcome,
            paper_outcome=self.paper_outcome if self.paper_outcome is not None else self.outcome,
            reason=self.reason,
            metrics=compute_metrics(log, lane_width, self.config.vehicle.width_m),
            route_name=self.route.name,
            route_start_s_m=self.route.route_start_s_m,
            route_end_s_m=self.route.route_end_s_m,
            log=log,
        )
