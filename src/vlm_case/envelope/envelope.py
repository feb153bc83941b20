"""U_safe = U_fric ∩ U_lon ∩ U_lat evaluated at once (paper Eq. 6), vectorised over states.

:func:`envelope_terms` is the single definition of every envelope quantity, generic over the
maths backend; :func:`evaluate_envelope` runs it on NumPy arrays after validating the input
and adds per-set membership. ``vlm_case.envelope.casadi_twin`` runs the same function on
CasADi symbols for the MPC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import (
    friction_margin_mps2,
    friction_usage,
    lateral_accel_mps2,
)
from vlm_case.envelope.lateral import (
    clearances_m,
    footprint_half_width_m,
    lateral_drift_m,
    lateral_response_mps2,
    outward_speeds_mps,
)
from vlm_case.envelope.longitudinal import (
    braking_capability_mps2,
    observability_margin_m,
    rss_distance_m,
    safe_distance_m,
)
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.ops import NUMPY, MathOps
from vlm_case.validation import InvalidInputError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
FloatLike = float | FloatArray
"""A scalar or an array of floats; state and action fields are stored as float64 arrays."""

MEMBERSHIP_TOL = 1e-9
"""Margins above -MEMBERSHIP_TOL count as inside (absorbs floating-point round-off only)."""

DEFAULT_LANE_WIDTH_M = 3.5
"""Lane width of both CARLA routes the paper drives."""


def _as_float_array(
    name: str,
    value: ArrayLike,
    *,
    non_negative: bool = False,
    positive: bool = False,
    allow_inf: bool = False,
) -> FloatArray:
    """Validate one input field (finite, signs) and return it as a float64 array."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name}: expected numbers, got {value!r}") from None
    if np.isnan(array).any():
        raise InvalidInputError(f"{name}: contains NaN")
    if allow_inf:
        if np.isneginf(array).any():
            raise InvalidInputError(f"{name}: contains -inf")
    elif np.isinf(array).any():
        raise InvalidInputError(f"{name}: must be finite")
    if non_negative and (array < 0.0).any():
        raise InvalidInputError(f"{name}: must be >= 0, got {array[array < 0.0].ravel()[0]!r}")
    if positive and (array <= 0.0).any():
        raise InvalidInputError(f"{name}: must be > 0, got {array[array <= 0.0].ravel()[0]!r}")
    return array


@dataclass(frozen=True)
class LaneState:
    """The envelope's view of the state x = [e_y, e_psi, v, s, dv], plus the road ahead.

    Every field is a float or an array (broadcast together). ``gap_m = inf`` means no valid
    lead: U_lon then holds trivially.

    Attributes:
        lateral_offset_m: e_y, offset of the reference point from the lane centre, + left.
        heading_error_rad: e_psi, vehicle heading minus lane heading, + counter-clockwise.
        speed_mps: v, ego speed (>= 0).
        gap_m: s, bumper-to-bumper gap to the lead (>= 0, inf = no lead).
        lead_speed_mps: v_L, lead speed (>= 0); dv = v_L - v.
        lane_width_m: w, width of the driven lane (> 0).
        curvature_ahead_1pm: kappa_max, the largest |curvature| over the preview (>= 0).
    """

    lateral_offset_m: FloatLike
    heading_error_rad: FloatLike
    speed_mps: FloatLike
    gap_m: FloatLike = math.inf
    lead_speed_mps: FloatLike = 0.0
    lane_width_m: FloatLike = DEFAULT_LANE_WIDTH_M
    curvature_ahead_1pm: FloatLike = 0.0

    def __post_init__(self) -> None:
        checks: dict[str, dict[str, bool]] = {
            "lateral_offset_m": {},
            "heading_error_rad": {},
            "speed_mps": {"non_negative": True},
            "gap_m": {"non_negative": True, "allow_inf": True},
            "lead_speed_mps": {"non_negative": True},
            "lane_width_m": {"positive": True},
            "curvature_ahead_1pm": {"non_negative": True},
        }
        for name, options in checks.items():
            object.__setattr__(self, name, _as_float_array(name, getattr(self, name), **options))

    @property
    def relative_speed_mps(self) -> FloatArray:
        """dv = v_L - v, in m/s."""
        lead = np.asarray(self.lead_speed_mps, dtype=np.float64)
        return np.asarray(lead - np.asarray(self.speed_mps, dtype=np.float64), dtype=np.float64)


@dataclass(frozen=True)
class Action:
    """u = [a, delta]: commanded longitudinal acceleration and front steering angle."""

    accel_mps2: FloatLike
    steer_rad: FloatLike

    def __post_init__(self) -> None:
        object.__setattr__(self, "accel_mps2", _as_float_array("accel_mps2", self.accel_mps2))
        steer = _as_float_array("steer_rad", self.steer_rad)
        if (np.abs(steer) >= 0.5 * math.pi).any():
            raise InvalidInputError("steer_rad: must lie strictly inside (-pi/2, pi/2)")
        object.__setattr__(self, "steer_rad", steer)


@dataclass(frozen=True)
class EnvelopeTerms:
    """Every quantity of U_safe, as NumPy arrays or CasADi expressions (same definitions)."""

    lateral_accel_mps2: Any
    friction_usage: Any
    friction_margin_mps2: Any
    braking_mps2: Any
    rss_distance_m: Any
    observability_margin_m: Any
    d_lon_m: Any
    lon_margin_m: Any
    outward_speed_left_mps: Any
    outward_speed_right_mps: Any
    footprint_half_width_m: Any
    clearance_left_m: Any
    clearance_right_m: Any
    lateral_response_mps2: Any
    drift_left_m: Any
    drift_right_m: Any
    lat_margin_left_m: Any
    lat_margin_right_m: Any

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Field names in order (the CasADi twin's output names)."""
        return tuple(f.name for f in fields(cls))


def envelope_terms(
    *,
    lateral_offset_m: Any,
    heading_error_rad: Any,
    speed_mps: Any,
    gap_m: Any,
    lead_speed_mps: Any,
    lane_width_m: Any,
    curvature_ahead_1pm: Any,
    accel_mps2: Any,
    steer_rad: Any,
    friction_coeff: Any,
    observability: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> EnvelopeTerms:
    """Compute every envelope quantity for states, actions and theta (no validation).

    This is the one definition of the envelope maths for both backends.
    """
    # U_fric (Eq. 9): the combined demand of the action against f_m mu g.
    lat_accel = lateral_accel_mps2(speed_mps, steer_rad, config, ops)
    # U_lon (Eqs. 10-12): shared-budget braking, RSS distance, observability margin.
    braking = braking_capability_mps2(speed_mps, curvature_ahead_1pm, friction_coeff, config, ops)
    d_lon = safe_distance_m(speed_mps, lead_speed_mps, braking, observability, config, ops)
    # U_lat (Eqs. 13-15): drift toward each edge against the yawed footprint's clearance.
    out_left, out_right = outward_speeds_mps(speed_mps, heading_error_rad, config, ops)
    clear_left, clear_right = clearances_m(
        lateral_offset_m, heading_error_rad, lane_width_m, config, ops
    )
    response = lateral_response_mps2(accel_mps2, friction_coeff, config, ops)
    drift_left = lateral_drift_m(out_left, response, config)
    drift_right = lateral_drift_m(out_right, response, config)
    return EnvelopeTerms(
        lateral_accel_mps2=lat_accel,
        friction_usage=friction_usage(accel_mps2, lat_accel, friction_coeff, config, ops),
        friction_margin_mps2=friction_margin_mps2(
            accel_mps2, lat_accel, friction_coeff, config, ops
        ),
        braking_mps2=braking,
        rss_distance_m=rss_distance_m(speed_mps, lead_speed_mps, braking, config, ops),
        observability_margin_m=observability_margin_m(speed_mps, observability, config, ops),
        d_lon_m=d_lon,
        lon_margin_m=gap_m - d_lon,
        outward_speed_left_mps=out_left,
        outward_speed_right_mps=out_right,
        footprint_half_width_m=footprint_half_width_m(heading_error_rad, config, ops),
        clearance_left_m=clear_left,
        clearance_right_m=clear_right,
        lateral_response_mps2=response,
        drift_left_m=drift_left,
        drift_right_m=drift_right,
        lat_margin_left_m=clear_left - drift_left,
        lat_margin_right_m=clear_right - drift_right,
    )


@dataclass(frozen=True)
class EnvelopeEvaluation(EnvelopeTerms):
    """Envelope quantities on NumPy arrays, with per-set and overall membership."""

    in_friction: BoolArray
    in_lon: BoolArray
    in_lat: BoolArray
    in_envelope: BoolArray

    def summary(self) -> dict[str, Any]:
        """Scalar evaluation as plain JSON-ready values (arrays become lists)."""
        return {name: _plain(getattr(self, name)) for name in (f.name for f in fields(self))}


def _plain(value: Any) -> Any:
    array = np.asarray(value)
    if array.ndim == 0:
        item = array.item()
        return item if not isinstance(item, float) or math.isfinite(item) else None
    return [_plain(item) for item in array]


def _theta_arrays(theta: EnvelopeParameters | tuple[ArrayLike, ArrayLike]) -> tuple[Any, Any]:
    if isinstance(theta, EnvelopeParameters):
        return np.float64(theta.friction_coeff), np.float64(theta.observability)
    friction, observability = theta
    mu = _as_float_array("friction_coeff", friction, positive=True)
    o_f = _as_float_array("observability", observability, non_negative=True)
    if (mu > 1.0).any():
        raise InvalidInputError("friction_coeff: must be <= 1")
    if (o_f > 1.0).any():
        raise InvalidInputError("observability: must be <= 1")
    return mu, o_f


def evaluate_envelope(
    state: LaneState,
    action: Action,
    theta: EnvelopeParameters | tuple[ArrayLike, ArrayLike],
    config: EnvelopeConfig | None = None,
) -> EnvelopeEvaluation:
    """Evaluate U_safe(x, theta) at states and actions (NumPy, vectorised).

    Args:
        state: lane-frame states (arrays broadcast together).
        action: actions [a, delta] to test.
        theta: envelope parameters, or a pair of arrays (mu, o_f) for many at once.
        config: envelope parameters; the defaults when omitted.

    Returns:
        All envelope quantities, signed margins and membership per set.
    """
    settings = config if config is not None else EnvelopeConfig()
    friction, observability = _theta_arrays(theta)
    terms = envelope_terms(
        lateral_offset_m=state.lateral_offset_m,
        heading_error_rad=state.heading_error_rad,
        speed_mps=state.speed_mps,
        gap_m=state.gap_m,
        lead_speed_mps=state.lead_speed_mps,
        lane_width_m=state.lane_width_m,
        curvature_ahead_1pm=state.curvature_ahead_1pm,
        accel_mps2=action.accel_mps2,
        steer_rad=action.steer_rad,
        friction_coeff=friction,
        observability=observability,
        config=settings,
    )
    in_friction = np.asarray(terms.friction_margin_mps2 >= -MEMBERSHIP_TOL)
    in_lon = np.asarray(terms.lon_margin_m >= -MEMBERSHIP_TOL)
    in_lat = np.asarray(
        (terms.lat_margin_left_m >= -MEMBERSHIP_TOL) & (terms.lat_margin_right_m >= -MEMBERSHIP_TOL)
    )
    return EnvelopeEvaluation(
        **{name: np.asarray(getattr(terms, name)) for name in EnvelopeTerms.names()},
        in_friction=in_friction,
        in_lon=in_lon,
        in_lat=in_lat,
        in_envelope=np.asarray(in_friction & in_lon & in_lat),
    )
