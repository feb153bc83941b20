"""A safety filter: the action in U_safe closest to what any controller wants.

The filter lets the envelope wrap any controller (PID, pure pursuit, a learned policy) as
the paper claims. It is a closed-form Euclidean projection in acceleration space:

1. U_lon constrains the state, not the action: if the gap is already shorter than d_lon,
   no action is in U_safe, and the filter applies the RSS proper response instead (brake at
   the braking b of U_lon, as hard as U_lat allows) and reports ``feasible = False``.
2. U_lat constrains the action only through |a| (braking leaves less grip to cancel a
   drift): c >= v_out rho + v_out^2 / (2 sqrt(F^2 - a^2)) is solved for the bound |a| <= A.
   If no a satisfies it (the drift cannot be stopped in time), the filter keeps the most
   lateral grip it can (a = 0) and reports ``feasible = False``.
3. U_fric is the disc a^2 + a_y^2 <= F^2 with a_y = v^2 tan(delta) / L, F = f_m mu g.
   The feasible set {a^2 + a_y^2 <= F^2, |a| <= A} is convex in (a, a_y); the desired
   (a, a_y) is projected onto it exactly by comparing the few candidate closest points (the
   point itself, its radial projection onto the disc, the clipped points on the two lines
   |a| = A), and delta is recovered from a_y.

The projection uses the envelope's exact expressions (smoothing widths, meant for the MPC,
are ignored), so its output is checked against :func:`evaluate_envelope` directly. Distance
is measured in m/s^2 on both axes: a correction of the steering costs what the lateral
acceleration it changes costs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import Action, LaneState, evaluate_envelope
from vlm_case.envelope.friction_circle import friction_limit_mps2
from vlm_case.envelope.parameters import EnvelopeParameters


@dataclass(frozen=True, slots=True)
class FilterResult:
    """Outcome of filtering one desired action.

    Attributes:
        accel_mps2: the filtered longitudinal acceleration command.
        steer_rad: the filtered steering angle.
        modified: True if the action differs from the desired one.
        feasible: False if U_safe was empty at this state (the proper response was applied).
        reason: why the action was changed ("" when it was not).
    """

    accel_mps2: float
    steer_rad: float
    modified: bool
    feasible: bool
    reason: str


def _scalar(value: object) -> float:
    array = np.asarray(value, dtype=np.float64)
    if array.size != 1:
        raise ValueError("the safety filter takes one state and one action at a time")
    return float(array.reshape(()))


def lateral_accel_bound_mps2(
    outward_speed_mps: float, clearance_m: float, limit_mps2: float, config: EnvelopeConfig
) -> float:
    """Largest |a| for which U_lat holds on one side, or -1 if none does.

    Solves c >= v_out rho_lat + v_out^2 / (2 a_resp), a_resp = sqrt(max(F^2 - a^2, floor^2)).
    """
    if outward_speed_mps <= 0.0:
        return math.inf if clearance_m >= 0.0 else -1.0
    room = clearance_m - outward_speed_mps * config.response_time_lat_s
    if room <= 0.0:
        return -1.0
    needed = outward_speed_mps**2 / (2.0 * room)  # the a_resp that stops the drift in time
    if needed <= config.lateral_response_floor_mps2:
        return math.inf
    if needed > limit_mps2:
        return -1.0
    return math.sqrt(limit_mps2**2 - needed**2)


def _project_disc_slab(
    accel: float, lat_accel: float, radius: float, accel_bound: float
) -> tuple[float, float]:
    """Closest point of {a^2 + a_y^2 <= radius^2, |a| <= accel_bound} to (accel, lat_accel)."""
    candidates: list[tuple[float, float]] = []
    norm = math.hypot(accel, lat_accel)
    if norm <= radius and abs(accel) <= accel_bound:
        return accel, lat_accel
    if norm > radius:
        radial = (accel * radius / norm, lat_accel * radius / norm)
        if abs(radial[0]) <= accel_bound:
            candidates.append(radial)
    edge = min(accel_bound, radius)
    half_chord = math.sqrt(max(radius**2 - edge**2, 0.0))
    for side in (edge, -edge):
        candidates.append((side, min(max(lat_accel, -half_chord), half_chord)))
    return min(candidates, key=lambda p: (p[0] - accel) ** 2 + (p[1] - lat_accel) ** 2)


def filter_action(
    state: LaneState,
    desired: Action,
    theta: EnvelopeParameters,
    config: EnvelopeConfig | None = None,
    accel_ceiling_mps2: float = math.inf,
) -> FilterResult:
    """Return the action in U_safe(x, theta) closest to ``desired`` (see module docstring).

    Args:
        state: one lane-frame state.
        desired: the controller's action.
        theta: envelope parameters in force.
        config: envelope parameters; the defaults when omitted.
        accel_ceiling_mps2: an upper bound on the acceleration from the road ahead (the
            curve-speed profile of :mod:`vlm_case.envelope.anticipation`); it yields to the
            lateral rule and the friction circle, which keep the car in its lane now.

    Returns:
        The filtered action, whether it changed, and whether U_safe was empty.
    """
    settings = (config if config is not None else EnvelopeConfig()).exact()
    accel, steer = _scalar(desired.accel_mps2), _scalar(desired.steer_rad)
    check = evaluate_envelope(state, desired, theta, settings)
    if bool(check.in_envelope) and accel <= accel_ceiling_mps2:
        return FilterResult(accel, steer, modified=False, feasible=True, reason="")

    speed = _scalar(state.speed_mps)
    radius = float(friction_limit_mps2(theta.friction_coeff, settings))
    gain = speed**2 / settings.wheelbase_m  # a_y = gain * tan(delta)
    bound = min(
        lateral_accel_bound_mps2(
            _scalar(check.outward_speed_left_mps), _scalar(check.clearance_left_m), radius, settings
        ),
        lateral_accel_bound_mps2(
            _scalar(check.outward_speed_right_mps),
            _scalar(check.clearance_right_m),
            radius,
            settings,
        ),
    )
    reasons: list[str] = []
    feasible = True
    if not bool(check.in_lon):
        # 1. The gap is already short: no action is safe; brake as the proper response does.
        feasible = False
        reasons.append("gap below d_lon: proper-response braking")
        accel = -float(check.braking_mps2)
    if bound < 0.0:
        # 2. The drift cannot be stopped before the edge: keep all grip for steering.
        feasible = False
        reasons.append("lateral drift cannot be stopped in time: a = 0")
        accel, bound = 0.0, 0.0
    elif not bool(check.in_lat):
        reasons.append("|a| limited by the lateral rule")
    if not bool(check.in_friction):
        reasons.append("friction circle")
    if accel > accel_ceiling_mps2:
        # The speed must stay where every curve ahead can still be taken: brake, as hard as
        # the lateral rule and the circle allow.
        reasons.append("capped by the curve-speed profile")
        accel = max(accel_ceiling_mps2, -min(bound, radius))
    # 3. Project (a, a_y) onto the disc and the |a| <= bound slab.
    lat_accel = gain * math.tan(steer)
    new_accel, new_lat_accel = _project_disc_slab(accel, lat_accel, radius, bound)
    new_steer = math.atan(new_lat_accel / gain) if gain > 0.0 else steer
    return FilterResult(
        accel_mps2=new_accel,
        steer_rad=new_steer,
        modified=(new_accel != _scalar(desired.accel_mps2)) or (new_steer != steer),
        feasible=feasible,
        reason="; ".join(reasons),
    )
