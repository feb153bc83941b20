"""One interface for everything that drives: observation and theta in, action and diagnostics
out."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.in_force import ContextInForce
from vlm_case.envelope.envelope import LaneState
from vlm_case.envelope.parameters import EnvelopeParameters

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Observation:
    """What a controller sees at one control step (lane frame, ego, lead, road ahead).

    Attributes:
        time_s: simulator time.
        s_m: ego arc length along the course.
        lateral_offset_m: e_y (+ left).
        heading_error_rad: e_psi (vehicle heading minus lane heading, not the course angle).
        speed_mps: ego speed.
        accel_mps2: the ego's current (lagged) acceleration.
        steer_rad: the current front steering angle.
        x_m, y_m, yaw_rad: ego pose in the world frame.
        lane_width_m: lane width here.
        preview_s_m: arc lengths ahead of the ego at which the preview is sampled.
        preview_curvature_1pm: lane curvature at those arc lengths.
        target_speed_mps: the ego's target speed.
        lead_valid: whether a lead is perceived.
        gap_m: bumper-to-bumper gap to the lead (inf without one).
        lead_speed_mps: lead speed (0 without one).
        context: the scene context in force, its age and status (what the perception
            pipeline hands the controller; theta is its image under Phi).
    """

    time_s: float
    s_m: float
    lateral_offset_m: float
    heading_error_rad: float
    speed_mps: float
    accel_mps2: float
    steer_rad: float
    x_m: float
    y_m: float
    yaw_rad: float
    lane_width_m: float
    preview_s_m: FloatArray
    preview_curvature_1pm: FloatArray
    target_speed_mps: float
    lead_valid: bool
    gap_m: float
    lead_speed_mps: float
    context: ContextInForce


def lane_state(observation: Observation, curvature_ahead_1pm: float) -> LaneState:
    """The envelope's view of an observation (no lead: an infinite gap)."""
    return LaneState(
        lateral_offset_m=observation.lateral_offset_m,
        heading_error_rad=observation.heading_error_rad,
        speed_mps=observation.speed_mps,
        gap_m=observation.gap_m if observation.lead_valid else math.inf,
        lead_speed_mps=observation.lead_speed_mps,
        lane_width_m=observation.lane_width_m,
        curvature_ahead_1pm=curvature_ahead_1pm,
    )


@dataclass(frozen=True, slots=True)
class ControlDiagnostics:
    """What a controller reports about one decision.

    Attributes:
        solve_time_s: wall time of the decision.
        iterations: solver iterations (0 for closed-form controllers).
        status: solver status or "ok".
        slack_used: total slack on softened constraints (0 if none).
        fallback: whether a fallback action replaced the controller's own.
        reason: why a fallback or a correction was applied ("" if none).
        active_constraints: names of constraints at their bound.
        theta_used: the envelope parameters the decision was made with (the frozen nominal
            values of a variant that does not adapt them), None for a controller that uses
            none (pure pursuit, VLM-MPC).
    """

    solve_time_s: float = 0.0
    iterations: int = 0
    status: str = "ok"
    slack_used: float = 0.0
    fallback: bool = False
    reason: str = ""
    active_constraints: tuple[str, ...] = field(default_factory=tuple)
    theta_used: EnvelopeParameters | None = None


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """An action u = [a, delta] with its diagnostics."""

    accel_mps2: float
    steer_rad: float
    diagnostics: ControlDiagnostics = field(default_factory=ControlDiagnostics)


class Controller(Protocol):
    """Anything that drives the ego."""

    name: str

    def reset(self) -> None:
        """Forget internal state (integrators, warm starts) before a new episode."""

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        """Decide the action for one control period."""
