"""VLM-MPC (Long et al. 2026) as the paper reproduces it: longitudinal MPC plus pure pursuit.

The context chooses the longitudinal MPC's desired speed, desired time headway and weights
(in the original, a VLM answers ``[N, Q, R, Q_h, desired_speed, desired_headway]`` after a
two-turn prompt; here a configurable table maps the context to the same numbers). The MPC
has no friction model and no lateral control: a pure-pursuit tracker steers. Its published
choices are the defaults: headway around 2.6 s, a hard 1 s minimum headway, 4.2 m standstill
distance, acceleration within [-3, 2.5] m/s^2.

The longitudinal problem is a QP over the horizon (OSQP): states [v, gap, a_act] with the
lead at constant speed, decisions a_k,

    min  sum Q (v_k - v_des)^2 + follow Q_h (gap_k - d_0 - h v_k)^2 + R a_k^2 + R_d (a_k - a_k-1)^2
                + w_slack sigma_k
    s.t. gap_k + sigma_k >= d_0 + h_min v_k    (softened only to stay feasible)
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.control.base import ControlDiagnostics, ControlOutput, Observation
from vlm_case.control.pure_pursuit.controller import PositionSource, follow_lane_steer_rad
from vlm_case.control.vlm_mpc.config import VlmMpcConfig
from vlm_case.envelope.parameters import EnvelopeParameters

USABLE_QP_STATUSES = frozenset({"solved", "solved inaccurate", "maximum iterations reached"})
"""OSQP statuses whose iterate is applied."""


class VlmMpcController:
    """The VLM-MPC baseline (see module docstring).

    VLM-MPC reads the scene context itself (its parameters come from labels, not from
    theta): the context in force, which every controller finds in
    :attr:`~vlm_case.control.base.Observation.context`.

    Args:
        route: lane-centre positions for the pure-pursuit tracker.
        config: the longitudinal MPC's settings and the context table.
    """

    name = "vlm-mpc"

    def __init__(self, route: PositionSource, config: VlmMpcConfig | None = None) -> None:
        self._route = route
        self.config = config if config is not None else VlmMpcConfig()
        self._solver = self._build()
        self._last_accel = 0.0

    def reset(self) -> None:
        """Forget the last command."""
        self._last_accel = 0.0

    def _build(self) -> ca.Function:
        c = self.config
        n, dt = c.horizon_steps, c.step_s
        accel = ca.MX.sym("a", n)
        slack = ca.MX.sym("sigma", n)
        # v0, gap0, v_lead, a_act0, a_prev, v_des, headway, follow flag, and the choice's
        # speed, headway and acceleration weights
        p = ca.MX.sym("p", 11)
        v, gap, a_act = p[0], p[1], p[3]
        v_lead, a_prev, v_des, headway, follow = p[2], p[4], p[5], p[6], p[7]
        speed_w, headway_w, accel_w = p[8], p[9], p[10]
        cost = ca.MX(0.0)
        rows = []
        for k in range(n):
            v_next = v + dt * a_act
            gap = gap + dt * (v_lead - v)
            a_act = a_act + dt * (accel[k] - a_act) / c.accel_lag_s
            v = v_next
            cost += (
                speed_w * (v - v_des) ** 2
                + follow * headway_w * (gap - c.standstill_m - headway * v) ** 2
            )
            cost += accel_w * accel[k] ** 2 + c.accel_rate_weight * (accel[k] - a_prev) ** 2
            cost += c.slack_weight * slack[k]
            rows.append(follow * (c.standstill_m + c.min_headway_s * v - gap) - slack[k])
            a_prev = accel[k]
        qp = {"x": ca.vertcat(accel, slack), "p": p, "f": cost, "g": ca.vertcat(*rows)}
        options: dict[str, Any] = {
            "print_time": False,
            "error_on_fail": False,
            # The QP's matrices as scalar expressions: evaluating the MX graph in CasADi's
            # virtual machine was 0.36 of a 0.86 ms call (the same numbers: 300 random
            # problems gave bit-identical solutions either way).
            "expand": True,
            "osqp": {"verbose": False},
        }
        return ca.qpsol("vlm_mpc", "osqp", qp, options)

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        """Longitudinal QP for the acceleration, pure pursuit for the steering."""
        del theta  # VLM-MPC has no envelope
        start = time.perf_counter()
        c = self.config
        # What the model read from the scene (the surface is ignored: no friction model).
        context = observation.context.context
        choice = c.table.choose(context.weather, context.time_of_day)
        follow = observation.lead_valid and observation.gap_m < c.follow_range_m
        v_des = choice.speed_factor * observation.target_speed_mps
        if follow:
            v_des = min(v_des, observation.lead_speed_mps)
        gap = observation.gap_m if follow else 1e3
        lead_speed = observation.lead_speed_mps if follow else observation.speed_mps
        parameters = [
            observation.speed_mps,
            gap,
            lead_speed,
            observation.accel_mps2,
            self._last_accel,
            v_des,
            choice.headway_s,
            float(follow),
            choice.speed_weight,
            choice.headway_weight,
            choice.accel_weight,
        ]
        n = c.horizon_steps
        lower = np.concatenate([np.full(n, c.accel_min_mps2), np.zeros(n)])
        upper = np.concatenate([np.full(n, c.accel_max_mps2), np.full(n, np.inf)])
        status, fallback, reason = "ok", False, ""
        try:
            result = self._solver(p=parameters, lbx=lower, ubx=upper, lbg=-np.inf, ubg=0.0)
            accel = float(np.asarray(result["x"]).ravel()[0])
            stats = self._solver.stats()
            status = str(stats.get("return_status", "ok"))
        except RuntimeError as error:
            accel, fallback, reason, status = c.accel_min_mps2, True, f"QP failed: {error}", "error"
        else:
            # OSQP stopping at its iteration cap (near standstill, where the problem turns
            # degenerate) still gives a usable, nearly feasible first action; anything else
            # that is not a solution (infeasible, non-convex) brakes.
            if not stats.get("success", False) and status not in USABLE_QP_STATUSES:
                accel, fallback, reason = c.accel_min_mps2, True, f"QP failed: {status}"
        if not np.isfinite(accel):
            accel, fallback, reason = c.accel_min_mps2, True, "QP returned a non-finite action"
        accel = min(max(accel, c.accel_min_mps2), c.accel_max_mps2)
        self._last_accel = accel
        steer = follow_lane_steer_rad(self._route, observation, c.steering)
        return ControlOutput(
            accel_mps2=accel,
            steer_rad=steer,
            diagnostics=ControlDiagnostics(
                solve_time_s=time.perf_counter() - start,
                status=status,
                fallback=fallback,
                reason=reason,
            ),
        )
