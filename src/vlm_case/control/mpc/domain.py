"""The problem data the MPC is solved for: outside this domain no solver is called."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlm_case.control.mpc.layout import STATE, ParameterLayout


@dataclass(frozen=True, slots=True)
class ValidatedDomain:
    """The problem data the MPC is solved for; outside it the braking fallback acts.

    fatrop is fast and robust inside this domain (fuzzed with random, unrelated consecutive
    states: no solve above 20 ms in 8,000), but given a physically absurd state it can
    enter a restoration phase that never returns (seen at |e_psi| 1.35 rad with a 0.9 1/m
    curve at 11 m/s, and with non-finite data). The bounds hold a margin over what the
    closed loop produces: the route loader caps |curvature| at 0.2 1/m, the loop ends a run
    at |e_psi| > 0.5 rad or when the car leaves its lane, and the vehicle's top speed is
    60 m/s.
    """

    max_speed_mps: float = 70.0
    max_curvature_1pm: float = 0.25
    max_heading_error_rad: float = 1.0
    max_lateral_offset_m: float = 10.0
    max_lane_width_m: float = 10.0
    max_accel_mps2: float = 15.0


DOMAIN = ValidatedDomain()


def implausible_problem_data(
    x0: np.ndarray, parameters: np.ndarray, layout: ParameterLayout
) -> str:
    """Why this step's problem is not solved ("" if it lies in :data:`DOMAIN`)."""
    if not np.isfinite(x0).all():
        return "initial state is not finite"
    if not np.isfinite(parameters).all():
        return "problem data is not finite"
    d = DOMAIN
    curvature = float(np.abs(parameters[layout.curvatures]).max(initial=0.0))
    checks = (
        (abs(x0[STATE.index("v")]), d.max_speed_mps, "speed", "m/s"),
        (abs(parameters[layout.scalar("speed_ref")]), d.max_speed_mps, "reference speed", "m/s"),
        (curvature, d.max_curvature_1pm, "curvature", "1/m"),
        (abs(x0[STATE.index("e_psi")]), d.max_heading_error_rad, "heading error", "rad"),
        (abs(x0[STATE.index("e_y")]), d.max_lateral_offset_m, "lateral offset", "m"),
        (abs(x0[STATE.index("a_act")]), d.max_accel_mps2, "acceleration", "m/s^2"),
        (parameters[layout.scalar("lane_width")], d.max_lane_width_m, "lane width", "m"),
    )
    for value, limit, what, unit in checks:
        if value > limit:
            return f"{what} {value:.3g} {unit} is outside the MPC's domain (<= {limit:g})"
    if parameters[layout.scalar("lane_width")] <= 0.0:
        return "lane width is not positive"
    return ""
