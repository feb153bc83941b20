"""One run stepped one control period at a time (plant 1 kHz, control 20 Hz).

The simulator clock drives everything, so a run is the same for a seed on any machine.
Composition (:mod:`vlm_case.episode.compose`) builds the world and the perception side; the
loop only steps them. Each control period it asks the perception side what the car knows
(a camera frame for the context runner when one is due, the context in force, theta),
builds the observation (with the seed's sensor noise), and, given the controller's action,
checks it, records the step, applies the termination rules and advances the world:

    observation, theta = loop.observe()          # pose, frame -> runner -> context -> theta
    output = controller.act(observation, theta)
    outcome = loop.apply(output)                 # record, classify, world.advance(...)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlm_case.control.base import ControlOutput, Observation
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import friction_usage, lateral_accel_mps2
from vlm_case.envelope.lateral import clearances_m
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.loop.config import LoopConfig
from vlm_case.loop.log_schema import LogRecorder, LogRow, RunLog
from vlm_case.loop.metrics import RunMetrics, compute_metrics, time_to_collision_s
from vlm_case.loop.outcome import (
    AT_REST_MPS,
    OVERRUN_OUTCOMES,
    Outcome,
    StepFacts,
    classify_step,
    paper_failure,
)
from vlm_case.loop.perception import Perception, Reading
from vlm_case.loop.world import World
from vlm_case.vehicle.config import VehicleConfig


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
class _Measured:
    """What one step measures of the true world (for the log and the termination rules)."""

    mu_true: float
    lane_width_m: float
    clearance_m: float
    gap_m: float
    lead_speed_mps: float
    closing_mps: float
    friction_usage: float


@dataclass(frozen=True, slots=True)
class LoopResult:
    """How the stepped run ended.

    Attributes:
        outcome: the one outcome label.
        paper_outcome: the outcome as the paper counts it (a failure's mode at the point the
            paper ends a failed run; see :mod:`vlm_case.loop.outcome`); ``outcome`` for
            every other run.
        reason: a sentence on why the run ended.
        metrics: the run's metrics.
        log: per-step columns (:class:`vlm_case.loop.log_schema.LogRow`).
    """

    outcome: Outcome
    paper_outcome: Outcome
    reason: str
    metrics: RunMetrics
    log: RunLog


class ClosedLoop:
    """One run, stepped one control period at a time (see module docstring).

    ``observe()`` gives the controller's observation and the theta in force; ``apply()``
    checks an action, records the step, applies the termination rules and, if the run goes
    on, advances the world. Build it with :func:`vlm_case.episode.compose.compose_loop`
    (or ``compose_run``), which the command line, the Gymnasium environment and the sweeps
    share.

    Args:
        world: the scenario, course, plant (at its start) and lead.
        perception: camera, context runner, Phi and friction estimate.
        settings: the loop's clocks, preview, timeout, overrun and sensor noise.
        vehicle: the ego's limits (an action beyond them is a controller fault).
        envelope: the footprint and friction margin the log and the rules measure with.
        rng: the sensor noise (composition drew the start's jitter from it first).
    """

    def __init__(
        self,
        world: World,
        perception: Perception,
        settings: LoopConfig,
        vehicle: VehicleConfig,
        envelope: EnvelopeConfig,
        rng: np.random.Generator,
    ) -> None:
        self.world = world
        self.perception = perception
        self.settings = settings
        self._vehicle = vehicle
        self._envelope = envelope
        self._rng = rng
        route, scenario = world.route, world.scenario
        nominal_time = (route.route_end_s_m - world.start_s_m) / scenario.target_speed_mps
        self.max_time_s = settings.timeout_factor * nominal_time + 30.0
        self._preview = np.arange(0.0, settings.preview_horizon_m + 1e-9, settings.preview_step_m)
        self._previous_speed_mps = world.plant.state.speed_mps
        self._recorder = LogRecorder()
        self.time_s = 0.0
        self.s_m = world.start_s_m
        self.outcome: Outcome | None = None
        self.paper_outcome: Outcome | None = None
        self.reason = ""
        self._overrun_until_s: float | None = None
        state = world.plant.state
        self._pose = route.project(state.x_m, state.y_m, state.yaw_rad, s_hint_m=self.s_m)

    @property
    def reading(self) -> Reading:
        """What the car knew at the last step (the conservative start before the first)."""
        return self.perception.reading

    @property
    def gap_m(self) -> float:
        """True bumper-to-bumper gap to the lead (inf without one)."""
        return self.world.gap_m(self.s_m)

    def observe(self) -> tuple[Observation, EnvelopeParameters]:
        """The observation (with sensor noise) and the theta in force at this step."""
        settings, rng, world = self.settings, self._rng, self.world
        # 1. Lane-frame pose.
        state = world.plant.state
        self._pose = world.route.project(state.x_m, state.y_m, state.yaw_rad, s_hint_m=self.s_m)
        driven_m = self._pose.s_m - self.s_m
        self.s_m = self._pose.s_m
        # 2. What the car knows: the context in force, theta, the friction estimate.
        lead_s = None if world.lead is None else world.lead.s_m
        reading = self.perception.sense(
            self.time_s,
            world.scenario,
            self._pose,
            lead_s,
            state,
            self._previous_speed_mps,
            driven_m,
        )
        self._previous_speed_mps = state.speed_mps
        # 3. The observation, with the seed's sensor noise.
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
            lane_width_m=float(world.route.lane_width_at(self.s_m)),
            preview_s_m=self.s_m + self._preview,
            preview_curvature_1pm=world.route.curvature_at(self.s_m + self._preview),
            target_speed_mps=world.scenario.target_speed_mps,
            lead_valid=world.lead is not None,
            gap_m=noisy_gap if world.lead is not None else math.inf,
            lead_speed_mps=0.0 if world.lead is None else world.lead.speed_mps,
            context=reading.in_force,
        )
        return observation, reading.theta

    def close(self) -> None:
        """Release the context worker and the camera."""
        self.perception.close()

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
            raise RuntimeError("the run has ended; compose a new loop")
        step, mu_true, problem = self._record(output)
        decided = None
        if problem:
            # 4. A bad action is never integrated: the run ends as a controller fault.
            decided = self._finish(Outcome.CONTROLLER_FAULT, f"controller fault: {problem}")
        elif self.outcome is None:
            decided = self._decide(step)
        if self.outcome is not None:
            self._end_overrun_if_due(step, controller_fault=bool(problem))
            if self._overrun_until_s is None:
                return decided  # nothing left to drive
        # 5. Advance the world by one control period.
        period = self.settings.control_period_s
        self.world.advance(output.steer_rad, output.accel_mps2, mu_true, period)
        self.time_s += period
        return decided

    def _decide(self, step: StepFacts) -> Outcome | None:
        """The outcome this step decides (the termination rules, then the timeout), if any."""
        outcome = classify_step(step, self._envelope.standstill_gap_m)
        if outcome is not None:
            where = self.s_m - self.world.route.route_start_s_m
            self._finish(outcome, f"{outcome} at s = {where:.1f} m of the route")
            if outcome in OVERRUN_OUTCOMES and self.settings.failure_overrun_s > 0.0:
                self._overrun_until_s = self.time_s + self.settings.failure_overrun_s
            return outcome
        if self.time_s >= self.max_time_s:
            return self._finish(Outcome.TIMEOUT, f"no outcome after {self.max_time_s:.0f} s")
        return None

    def _end_overrun_if_due(self, step: StepFacts, controller_fault: bool) -> None:
        """During an overrun: stop at the paper's failure, a stop, the route's end or time."""
        if self._overrun_until_s is None:
            return
        failure = paper_failure(step)
        if failure is not None:
            self.paper_outcome = failure
        ended = (
            failure is not None
            or controller_fault
            or step.ego_speed_mps < AT_REST_MPS
            or step.route_completed
            or self.time_s >= self._overrun_until_s - 1e-9
        )
        if ended:
            self._overrun_until_s = None

    def _record(self, output: ControlOutput) -> tuple[StepFacts, float, str]:
        """Log this step; the facts the rules read, the true friction under the car, and why
        the action is bad ("" if it is not)."""
        problem = _action_problem(output, self._vehicle)
        measured = self._measure()
        self._recorder.add(self._log_row(output, measured, problem))
        lead, route = self.world.lead, self.world.route
        step = StepFacts(
            footprint_clearance_m=measured.clearance_m,
            heading_error_rad=self._pose.heading_error_rad,
            lateral_offset_m=self._pose.lateral_offset_m,
            lane_width_m=measured.lane_width_m,
            gap_m=measured.gap_m,
            ego_speed_mps=self.world.plant.state.speed_mps,
            lead_speed_mps=measured.lead_speed_mps,
            lead_stopping=lead is not None and lead.braking,
            on_route=self.s_m >= route.route_start_s_m,
            route_completed=self.s_m >= route.route_end_s_m,
        )
        return step, measured.mu_true, problem

    def _measure(self) -> _Measured:
        """The step's true quantities: friction, lane, clearance, gap, closing, grip used."""
        world, envelope = self.world, self._envelope
        state, pose = world.plant.state, self._pose
        mu_true = world.scenario.friction.at(self.s_m)
        lane_width = float(world.route.lane_width_at(self.s_m))
        left, right = clearances_m(
            pose.lateral_offset_m, pose.heading_error_rad, lane_width, envelope
        )
        lead_speed = 0.0 if world.lead is None else world.lead.speed_mps
        lat_accel = lateral_accel_mps2(state.speed_mps, state.steer_rad, envelope)
        demand = float(friction_usage(state.accel_actual_mps2, lat_accel, mu_true, envelope))
        return _Measured(
            mu_true=mu_true,
            lane_width_m=lane_width,
            clearance_m=float(min(left, right)),
            gap_m=self.gap_m,
            lead_speed_mps=lead_speed,
            closing_mps=state.speed_mps - lead_speed,
            friction_usage=demand,
        )

    def _log_row(self, output: ControlOutput, measured: _Measured, problem: str) -> LogRow:
        """The step's log row (the commanded action is NaN where it is bad)."""
        world, envelope, reading = self.world, self._envelope, self.reading
        state, pose, lead = world.plant.state, self._pose, world.lead
        m = measured
        used, estimate = output.diagnostics.theta_used, reading.estimate
        events = "; ".join(
            f"frame {e.frame_id} {e.kind}: {e.detail}" for e in self.perception.drain_events()
        )
        lead_x, lead_y = math.nan, math.nan
        if lead is not None:
            lead_x, lead_y = (float(v) for v in world.route.position_at(lead.s_m))
        return LogRow(
            time_s=self.time_s,
            s_m=self.s_m,
            x_m=state.x_m,
            y_m=state.y_m,
            yaw_rad=state.yaw_rad,
            lateral_offset_m=pose.lateral_offset_m,
            heading_error_rad=pose.heading_error_rad,
            speed_mps=state.speed_mps,
            gap_m=m.gap_m,
            relative_speed_mps=-m.closing_mps,
            ttc_s=float(time_to_collision_s(np.asarray(m.gap_m), np.asarray(m.closing_mps))),
            mu_true=m.mu_true,
            context_event=events,
            context_in_force="/".join(reading.in_force.context.to_json_dict().values()),
            context_age_s=reading.in_force.age_s,
            context_status=str(reading.in_force.status),
            mu_context=reading.mu_context,
            mu_estimate=math.nan if estimate is None else estimate.mean,
            mu_estimate_low=math.nan if estimate is None else estimate.low,
            mu_estimate_high=math.nan if estimate is None else estimate.high,
            mu_loop=reading.theta.friction_coeff,
            o_f_context=reading.theta.observability,
            mu_used=math.nan if used is None else used.friction_coeff,
            o_f_used=math.nan if used is None else used.observability,
            accel_cmd_mps2=math.nan if problem else output.accel_mps2,
            steer_cmd_rad=math.nan if problem else output.steer_rad,
            accel_applied_mps2=state.accel_actual_mps2,
            steer_applied_rad=state.steer_rad,
            friction_usage=m.friction_usage,
            grip_usage=m.friction_usage * envelope.friction_margin,
            footprint_clearance_m=m.clearance_m,
            lane_width_m=m.lane_width_m,
            lead_s_m=math.nan if lead is None else lead.s_m,
            lead_x_m=lead_x,
            lead_y_m=lead_y,
            lead_speed_mps=m.lead_speed_mps,
            lead_accel_mps2=0.0 if lead is None else lead.accel_mps2,
            solve_time_s=float(output.diagnostics.solve_time_s),
            iterations=int(output.diagnostics.iterations),
            slack_used=float(output.diagnostics.slack_used),
            fallback=bool(output.diagnostics.fallback),
            solver_status=output.diagnostics.status,
            after_outcome=self.outcome is not None,
        )

    def _finish(self, outcome: Outcome, reason: str) -> Outcome:
        self.outcome, self.reason = outcome, reason
        self.paper_outcome = outcome
        return outcome

    def result(self) -> LoopResult:
        """How the run ended, once its outcome is decided (raises before).

        Called during a failure's overrun (the Gymnasium environment ends its episodes at
        the outcome), the log and the paper's count stop where the run stopped.
        """
        if self.outcome is None:
            raise RuntimeError("the run has not ended yet")
        log = self._recorder.arrays()
        lane_width = np.asarray(self.world.route.lane_width_at(log["s_m"]), dtype=np.float64)
        return LoopResult(
            outcome=self.outcome,
            paper_outcome=self.paper_outcome if self.paper_outcome is not None else self.outcome,
            reason=self.reason,
            metrics=compute_metrics(log, lane_width, self._vehicle.width_m),
            log=log,
        )
