"""U_lon: the visibility-aware RSS following distance (paper Eqs. 10-12).

The safe gap is the RSS same-direction distance with context-dependent braking, plus the
observability margin and the standstill gap:

    b      = min(sqrt((f_m mu g)^2 - (v^2 kappa_max)^2), b_max[, b_L])        (shared budget)
    d_rss  = max(0, v rho + a_bar rho^2 / 2 + (v + a_bar rho)^2 / (2 b) - v_L^2 / (2 b_L))
    Delta  = (d0 + tau v) (1 - o_f)^alpha                                     (Eq. 11)
    d_lon  = d_rss + Delta + d_stop

The standstill gap is added, as ad-rss adds its ``min_longitudinal_safety_distance``: that is
what makes the proper response end at rest with a gap of at least d_stop. (Taking
max(d_rss + Delta, d_stop) instead would only guarantee a final gap of Delta.)
"""

from __future__ import annotations

from typing import Any

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import friction_limit_mps2
from vlm_case.ops import NUMPY, MathOps, smooth_max, smooth_min


def braking_capability_mps2(
    speed_mps: Any,
    curvature_ahead_1pm: Any,
    friction_coeff: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """Braking b the RSS distance may assume, in m/s^2: what the circle leaves after the curve.

    1. The curve ahead needs the lateral acceleration v^2 |kappa_max| to hold the lane.
    2. The friction circle leaves sqrt((f_m mu g)^2 - (v^2 kappa_max)^2) for braking
       (floored at ``braking_floor_mps2`` once the curve alone exhausts the budget).
    3. The mechanical limit b_max caps it, and so does b_L unless ``limit_braking_to_lead``
       is off (see :class:`EnvelopeConfig`).
    On a straight road with f_m = 1 this is the paper's b(mu) = min(mu g, b_max).
    """
    width = config.smoothing.accel_mps2
    limit = friction_limit_mps2(friction_coeff, config)
    curve_demand = speed_mps**2 * curvature_ahead_1pm
    residual_sq = limit**2 - curve_demand**2
    braking = ops.sqrt(smooth_max(ops, residual_sq, config.braking_floor_mps2**2, width**2))
    braking = smooth_min(ops, braking, config.max_brake_mps2, width)
    if config.limit_braking_to_lead:
        braking = smooth_min(ops, braking, config.lead_max_brake_mps2, width)
    return braking


def rss_distance_m(
    speed_mps: Any,
    lead_speed_mps: Any,
    braking_mps2: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """Nominal RSS same-direction safe distance (paper Eq. 10 without its margin), in m.

    The ego accelerates at up to a_bar for rho_lon, then brakes at ``braking_mps2``; the
    lead brakes at up to b_L. The distance is floored at zero (a much faster lead needs none).
    """
    rho = config.response_time_lon_s
    a_bar = config.response_accel_mps2
    speed_after_response = speed_mps + a_bar * rho
    raw = (
        speed_mps * rho
        + 0.5 * a_bar * rho**2
        + speed_after_response**2 / (2.0 * braking_mps2)
        - lead_speed_mps**2 / (2.0 * config.lead_max_brake_mps2)
    )
    return smooth_max(ops, raw, 0.0, config.smoothing.accel_mps2)


def observability_margin_m(
    speed_mps: Any, observability: Any, config: EnvelopeConfig, ops: MathOps = NUMPY
) -> Any:
    """Delta_lon = (d0 + tau v) (1 - o_f)^alpha, in m (paper Eq. 11); zero at o_f = 1."""
    base = config.margin_base_m + config.margin_headway_s * speed_mps
    return base * ops.power(1.0 - observability, config.margin_exponent)


def safe_distance_m(
    speed_mps: Any,
    lead_speed_mps: Any,
    braking_mps2: Any,
    observability: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """d_lon = d_rss + Delta_lon + d_stop, the gap U_lon requires, in m."""
    return (
        rss_distance_m(speed_mps, lead_speed_mps, braking_mps2, config, ops)
        + observability_margin_m(speed_mps, observability, config, ops)
        + config.standstill_gap_m
    )
