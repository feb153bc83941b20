"""Anticipation: the highest speed from which every curve ahead can still be taken.

U_fric, U_lon and U_lat constrain the present action; none of them stops a controller from
carrying a speed that no braking inside the friction budget can bring down to what the next
curve allows. On a long straight before a snowy curve that is exactly what happened: a
horizon of 4 s (100 m at 90 km/h) begins braking too late. The speed profile below closes
that hole and makes the envelope recursively feasible along the road the car can see:

1. At each preview sample j the friction circle allows v_j^2 |kappa_j| <= f_m mu g, so
   v_curve,j = sqrt(f_m mu g / |kappa_j|).
2. The last sample keeps its own curve speed: beyond the preview the road is taken to go on
   as it ends.
3. Going backwards, a speed is allowed at sample j if braking from it over the segment to
   j + 1 reaches the allowed speed there: v_j^2 <= v_{j+1}^2 + 2 b_j ds, with b_j a share
   beta (``anticipation_braking_share``, 0.8) of the braking the circle leaves beside the
   lateral demand in that segment, sqrt((f_m mu g)^2 - (v_{j+1}^2 kappa_seg)^2),
   kappa_seg the larger |kappa| of its ends. The rest is in reserve: a car that lags behind
   the profile (its actuator does by 0.2 s) can still brake back under it.

If the car keeps v(s) <= v_max(s), braking at the profile's rate always reaches every curve
of the preview at or below its friction-limited speed, and the profile one step later is
again reachable: the plan at every step can still reach each curve at its limit (recursive
feasibility). The guarantee covers the curves the preview shows, so the preview must reach
beyond the MPC's horizon by at least a stopping distance: the default 300 m shows a curve at
least 200 m beyond the 4 s horizon at 90 km/h, more than the 187 m a stop from 90 km/h
takes on snow at f_m mu g = 1.67 m/s^2. The MPC imposes the profile on every predicted
state (softened with an exact penalty, so a sudden drop of mu is not infeasible) and the
safety filter caps the acceleration with it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import friction_limit_mps2

FloatArray = NDArray[np.float64]

STRAIGHT_SPEED_MPS = 1e3
"""Stands in for the unbounded curve speed of a straight (no curvature)."""


def curve_speed_profile_mps(
    preview_s_m: ArrayLike,
    preview_curvature_1pm: ArrayLike,
    friction_coeff: float,
    config: EnvelopeConfig,
) -> FloatArray:
    """v_max at each preview sample (see the module docstring), in m/s.

    Args:
        preview_s_m: increasing arc lengths of the preview samples (the first is the car's).
        preview_curvature_1pm: lane curvature at those samples.
        friction_coeff: the mu the envelope assumes.
        config: envelope parameters (f_m, g).
    """
    s = np.asarray(preview_s_m, dtype=np.float64)
    curvature = np.abs(np.asarray(preview_curvature_1pm, dtype=np.float64))
    budget = float(friction_limit_mps2(friction_coeff, config))
    share = config.anticipation_braking_share
    # 1. The friction-limited speed of each sample (squared).
    gentlest = budget / STRAIGHT_SPEED_MPS**2  # below this, a curve limits nothing
    curve_sq = budget / np.maximum(curvature, gentlest)
    # 2. Beyond the preview the road goes on as it ends.
    # 3. Backwards: what braking over each segment can bring down to the next sample (a
    #    recursion, run on Python floats: a control step computes it for every solve).
    #    The conditionals are min() and max() written out (the same results, NaN included).
    curves = curve_sq.tolist()
    segment_curvature = np.maximum(curvature[:-1], curvature[1:]).tolist()
    steps = np.diff(s).tolist()
    budget_sq, sqrt = budget**2, math.sqrt
    allowed = curves[-1]
    allowed_sq = curves.copy()
    for j in range(len(curves) - 2, -1, -1):
        lateral = allowed * segment_curvature[j]
        room = budget_sq - lateral**2
        braking = share * sqrt(0.0 if room < 0.0 else room)
        reach = allowed + 2.0 * braking * steps[j]
        curve = curves[j]
        allowed = reach if reach < curve else curve
        allowed_sq[j] = allowed
    return np.sqrt(np.asarray(allowed_sq, dtype=np.float64))


def speed_limit_at_mps(
    s_m: ArrayLike, preview_s_m: ArrayLike, profile_mps: ArrayLike
) -> FloatArray:
    """v_max at arc lengths ``s_m`` (v^2 linear between samples: constant braking).

    Arc lengths beyond the last sample get its value.
    """
    squared = np.asarray(profile_mps, dtype=np.float64) ** 2
    at = np.asarray(s_m, dtype=np.float64)
    samples = np.asarray(preview_s_m, dtype=np.float64)
    return np.asarray(np.sqrt(np.interp(at, samples, squared)), dtype=np.float64)


def anticipation_accel_ceiling_mps2(
    speed_mps: float,
    s_m: float,
    preview_s_m: ArrayLike,
    profile_mps: ArrayLike,
    *,
    accel_mps2: float = 0.0,
    accel_lag_s: float = 0.0,
) -> float:
    """The largest acceleration command that keeps the speed under the profile ahead.

    1. A command acts through the actuator's lag: predict speed and position ``accel_lag_s``
       ahead with the acceleration acting now.
    2. From there, the largest constant acceleration that stays at or under v_max at every
       preview sample ahead: min_j (v_max,j^2 - v^2) / (2 (s_j - s)). Far below the
       profile it is loose (positive); on it, it brakes at the profile's own rate; above
       it, harder.

    The safety filter caps a controller's command with it.
    """
    lag = max(accel_lag_s, 0.0)
    speed = max(speed_mps + accel_mps2 * lag, 0.0)
    position = s_m + max(speed_mps, 0.0) * lag + 0.5 * accel_mps2 * lag**2
    samples = np.asarray(preview_s_m, dtype=np.float64)
    limits = np.asarray(profile_mps, dtype=np.float64)
    ahead = samples > position + 1e-6
    if not ahead.any():
        return float(np.inf)
    distance = samples[ahead] - position
    return float(np.min((limits[ahead] ** 2 - speed**2) / (2.0 * distance)))
