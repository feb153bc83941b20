"""A reference controller: pure-pursuit steering and a PI speed loop.

A plain baseline that ignores theta, which is what the safety filter exists to wrap
(``pure-pursuit+filter``), and the lateral tracker of VLM-MPC. Steering follows Coulter's pure
pursuit: aim at the lane centre a look-ahead distance ahead and steer onto the circle through
it, ``delta = atan(2 L sin(alpha) / l_d)``. Speed is a PI loop on the target speed, clipped to
the actuator range; behind a lead the target drops to hold a time gap.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

import numpy as np

from vlm_case.control.base import ControlDiagnostics, ControlOutput, Observation
from vlm_case.control.pure_pursuit.config import PurePursuitConfig
from vlm_case.envelope.parameters import EnvelopeParameters


class PositionSource(Protocol):
    """Anything that gives the lane-centre position at an arc length (e.g. a Route)."""

    def position_at(self, s_m: float) -> tuple[np.typing.NDArray[np.float64], ...]: ...


def lookahead_m(speed_mps: float, p: PurePursuitConfig) -> float:
    """Look-ahead distance l_d = max(l_min, t_la v)."""
    return max(p.min_lookahead_m, p.lookahead_time_s * speed_mps)


def pure_pursuit_steer_rad(
    x_m: float,
    y_m: float,
    yaw_rad: float,
    target_x_m: float,
    target_y_m: float,
    p: PurePursuitConfig,
) -> float:
    """Steering angle that puts the rear-axle circle through the target point."""
    dx, dy = target_x_m - x_m, target_y_m - y_m
    distance = math.hypot(dx, dy)
    if distance < 1e-6:
        return 0.0
    alpha = math.atan2(dy, dx) - yaw_rad
    steer = math.atan2(2.0 * p.wheelbase_m * math.sin(alpha), distance)
    return max(-p.steer_max_rad, min(p.steer_max_rad, steer))


def follow_lane_steer_rad(
    route: PositionSource, observation: Observation, p: PurePursuitConfig
) -> float:
    """Pure pursuit of the lane centre one look-ahead distance ahead of the ego."""
    target_x, target_y = route.position_at(observation.s_m + lookahead_m(observation.speed_mps, p))
    return pure_pursuit_steer_rad(
        observation.x_m, observation.y_m, observation.yaw_rad, float(target_x), float(target_y), p
    )


class SpeedPI:
    """PI speed loop with anti-windup (the integral freezes while the output saturates)."""

    def __init__(self, p: PurePursuitConfig, period_s: float) -> None:
        self._p = p
        self._period_s = period_s
        self._integral = 0.0

    def accel_mps2(self, target_speed_mps: float, speed_mps: float) -> float:
        """Acceleration command for one control period."""
        error = target_speed_mps - speed_mps
        raw = self._p.speed_gain_per_s * error + self._p.speed_integral_gain_per_s2 * (
            self._integral + error * self._period_s
        )
        command = max(self._p.accel_min_mps2, min(self._p.accel_max_mps2, raw))
        if command == raw:
            self._integral += error * self._period_s
        return command


class PurePursuitController:
    """The reference controller: pure pursuit on the lane centre, PI on speed, gap keeping.

    With a lead, the speed target drops to hold a time gap: ``v_ref = min(v_target,
    v_lead + k_gap (gap - d_0 - t_h v))``. It ignores theta: it is the kind of controller the
    safety filter exists to wrap.
    """

    name = "pure-pursuit"

    def __init__(
        self,
        route: PositionSource,
        parameters: PurePursuitConfig | None = None,
        *,
        period_s: float = 0.05,
    ) -> None:
        self._route = route
        self._p = parameters if parameters is not None else PurePursuitConfig()
        self._period_s = period_s
        self._speed = SpeedPI(self._p, period_s)

    def reset(self) -> None:
        """Clear the speed loop's integral."""
        self._speed = SpeedPI(self._p, self._period_s)

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        """Steer at the look-ahead point; track the (gap-limited) speed target."""
        del theta
        start = time.perf_counter()
        steer = follow_lane_steer_rad(self._route, observation, self._p)
        speed_ref = observation.target_speed_mps
        p = self._p
        if observation.lead_valid:
            desired = p.standstill_gap_m + p.time_gap_s * observation.speed_mps
            follow = observation.lead_speed_mps + p.gap_gain_per_s * (observation.gap_m - desired)
            speed_ref = max(0.0, min(speed_ref, follow))
        accel = self._speed.accel_mps2(speed_ref, observation.speed_mps)
        if observation.lead_valid and observation.gap_m < p.standstill_gap_m:
            accel = self._p.accel_min_mps2
        diagnostics = ControlDiagnostics(solve_time_s=time.perf_counter() - start)
        return ControlOutput(accel_mps2=accel, steer_rad=steer, diagnostics=diagnostics)
