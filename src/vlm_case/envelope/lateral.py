"""U_lat: an RSS rule against the lane edges (paper Eqs. 13-15, sign-corrected: see
docs/design.md, "Lane frame and sign convention").

Lane frame (ISO 8855): e_y is positive to the LEFT, so

    v_out_L = max(0,  v sin e_psi)      v_out_R = max(0, -v sin e_psi)
    h       = (L_v |sin e_psi| + w_v |cos e_psi|) / 2      (yawed footprint half-width)
    c_L     = w/2 - e_y - h             c_R     = w/2 + e_y - h
    a_resp  = sqrt((f_m mu g)^2 - a^2)  (what braking leaves for cancelling the drift)
    d_lat   = v_out rho_lat + v_out^2 / (2 a_resp)

and U_lat requires c_L >= d_lat_L and c_R >= d_lat_R. Braking harder while drifting
outward leaves less lateral grip and lengthens the drift: the coupling of Eq. 13.
"""

from __future__ import annotations

from typing import Any

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import friction_limit_mps2
from vlm_case.ops import NUMPY, MathOps, smooth_abs, smooth_max


def outward_speeds_mps(
    speed_mps: Any, heading_error_rad: Any, config: EnvelopeConfig, ops: MathOps = NUMPY
) -> tuple[Any, Any]:
    """Lateral speeds toward the left and right lane edges, (v_out_L, v_out_R), in m/s."""
    lateral_speed = speed_mps * ops.sin(heading_error_rad)
    width = config.smoothing.speed_mps
    return (
        smooth_max(ops, lateral_speed, 0.0, width),
        smooth_max(ops, -lateral_speed, 0.0, width),
    )


def footprint_half_width_m(
    heading_error_rad: Any, config: EnvelopeConfig, ops: MathOps = NUMPY
) -> Any:
    """Half the lateral extent of the yawed vehicle rectangle across the lane, in m."""
    width = config.smoothing.trig
    return 0.5 * (
        config.vehicle_length_m * smooth_abs(ops, ops.sin(heading_error_rad), width)
        + config.vehicle_width_m * smooth_abs(ops, ops.cos(heading_error_rad), width)
    )


def clearances_m(
    lateral_offset_m: Any,
    heading_error_rad: Any,
    lane_width_m: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> tuple[Any, Any]:
    """Distances (c_L, c_R) from the footprint's outer corners to the lane edges, in m."""
    reach = footprint_half_width_m(heading_error_rad, config, ops)
    half_lane = 0.5 * lane_width_m
    return half_lane - lateral_offset_m - reach, half_lane + lateral_offset_m - reach


def lateral_response_mps2(
    accel_mps2: Any, friction_coeff: Any, config: EnvelopeConfig, ops: MathOps = NUMPY
) -> Any:
    """a_y_resp = sqrt((f_m mu g)^2 - a^2), floored, in m/s^2: grip left to stop a drift."""
    limit = friction_limit_mps2(friction_coeff, config)
    floor_sq = config.lateral_response_floor_mps2**2
    residual_sq = limit**2 - accel_mps2**2
    return ops.sqrt(smooth_max(ops, residual_sq, floor_sq, config.smoothing.accel_mps2**2))


def lateral_drift_m(
    outward_speed_mps: Any, lateral_response_mps2_: Any, config: EnvelopeConfig
) -> Any:
    """Worst-case drift toward an edge, v_out rho_lat + v_out^2 / (2 a_y_resp), in m."""
    return outward_speed_mps * config.response_time_lat_s + outward_speed_mps**2 / (
        2.0 * lateral_response_mps2_
    )
