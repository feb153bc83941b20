"""Any controller, wrapped by the envelope's safety filter (the paper's controller-agnostic claim).

The wrapped controller decides; the filter replaces its action by the closest action in
U_safe(x, theta) (see :func:`vlm_case.envelope.safety_filter.filter_action`), with the
acceleration capped by the curve-speed profile of the road ahead
(:mod:`vlm_case.envelope.anticipation`). Where U_safe is empty the filter applies the proper
response and the diagnostics say so.
"""

from __future__ import annotations

import time
from dataclasses import replace

from vlm_case.control.base import Controller, ControlOutput, Observation, lane_state
from vlm_case.control.preview import curvature_over_window, stopping_window_m
from vlm_case.envelope.anticipation import anticipation_accel_ceiling_mps2, curve_speed_profile_mps
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import Action
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.envelope.safety_filter import filter_action


class SafetyFilteredController:
    """``inner``'s actions, projected into U_safe.

    Args:
        inner: the controller to wrap.
        envelope: envelope parameters.
        steer_max_rad: actuator bound applied after the projection.
        accel_lag_s: the actuator lag between a command and the acceleration it produces
            (the vehicle's), which the curve-speed cap looks through.
    """

    def __init__(
        self,
        inner: Controller,
        envelope: EnvelopeConfig | None = None,
        steer_max_rad: float = 0.5,
        accel_lag_s: float = 0.2,
    ) -> None:
        self.inner = inner
        self.envelope = envelope if envelope is not None else EnvelopeConfig()
        self.name = f"{inner.name}+filter"
        self._steer_max_rad = steer_max_rad
        self._accel_lag_s = accel_lag_s

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.inner.reset()

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        """Let the inner controller decide, then filter its action."""
        start = time.perf_counter()
        desired = self.inner.act(observation, theta)
        window = stopping_window_m(observation.speed_mps, theta.friction_coeff, self.envelope)
        curvature = curvature_over_window(
            observation.preview_s_m,
            observation.preview_curvature_1pm,
            observation.s_m,
            window,
        )
        state = lane_state(observation, float(curvature[0]))
        profile = curve_speed_profile_mps(
            observation.preview_s_m,
            observation.preview_curvature_1pm,
            theta.friction_coeff,
            self.envelope,
        )
        ceiling = anticipation_accel_ceiling_mps2(
            observation.speed_mps,
            observation.s_m,
            observation.preview_s_m,
            profile,
            accel_mps2=observation.accel_mps2,
            accel_lag_s=self._accel_lag_s,
        )
        result = filter_action(
            state,
            Action(desired.accel_mps2, desired.steer_rad),
            theta,
            self.envelope,
            accel_ceiling_mps2=ceiling,
        )
        steer = max(-self._steer_max_rad, min(self._steer_max_rad, result.steer_rad))
        diagnostics = replace(
            desired.diagnostics,
            solve_time_s=time.perf_counter() - start,
            fallback=desired.diagnostics.fallback or not result.feasible,
            reason="; ".join(r for r in (desired.diagnostics.reason, result.reason) if r),
            active_constraints=desired.diagnostics.active_constraints
            + (("safety_filter",) if result.modified else ()),
            theta_used=theta,
        )
        return ControlOutput(result.accel_mps2, steer, diagnostics)
