"""The RSS proper response, simulated in closed form, to check the envelope's guarantee.

The guarantee (docs/design.md, "The envelope's defaults"): from a state inside U_safe, with the
lead braking at no more than b_L, the proper response ends without collision, at standstill
with a gap of at least d_stop, and without crossing a lane edge. As in RSS the two directions
are argued separately:

* longitudinal: the ego may accelerate at up to a_bar during rho_lon, then brakes at the
  braking b of U_lon (inside the friction circle after the curve ahead) until it stops;
  the lead brakes at any constant rate up to b_L from the start;
* lateral: the outward lateral speed persists for rho_lat, then is cancelled at the lateral
  deceleration a_y_resp that the action's longitudinal acceleration leaves in the circle,
  at constant speed; the footprint follows the heading that the lateral speed implies.

The motions are piecewise constant-acceleration, so they are evaluated exactly on a dense
time grid that includes every breakpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.lateral import footprint_half_width_m

FloatArray = NDArray[np.float64]


def _travel(
    time_s: FloatArray, speed_mps: float, accel_mps2: float
) -> tuple[FloatArray, FloatArray]:
    """Distance and speed after ``time_s`` at constant acceleration, never reversing."""
    moving = time_s if accel_mps2 >= 0.0 else np.minimum(time_s, speed_mps / -accel_mps2)
    distance = speed_mps * moving + 0.5 * accel_mps2 * moving**2
    return distance, speed_mps + accel_mps2 * moving


EDGE_TOLERANCE_M = 1e-9
"""Clearance below zero that still counts as on the edge: a footprint started exactly on the
edge reads -5e-16 m after the arithmetic of its own clearance."""


@dataclass(frozen=True)
class LongitudinalResponse:
    """Ego and lead motion during the longitudinal proper response.

    Attributes:
        time_s: sample times, from 0 to the ego's stop.
        gap_m: bumper-to-bumper gap at each time.
        min_gap_m: smallest gap over the response (<= 0 means a collision).
        final_gap_m: gap once the ego has stopped.
        ego_stop_time_s: when the ego comes to rest.
    """

    time_s: FloatArray
    gap_m: FloatArray
    min_gap_m: float
    final_gap_m: float
    ego_stop_time_s: float

    @property
    def collided(self) -> bool:
        """True if the gap closed at any time."""
        return self.min_gap_m <= 0.0


def longitudinal_proper_response(
    *,
    speed_mps: float,
    lead_speed_mps: float,
    gap_m: float,
    braking_mps2: float,
    config: EnvelopeConfig,
    lead_brake_mps2: float | None = None,
    response_accel_mps2: float | None = None,
    samples: int = 20_001,
) -> LongitudinalResponse:
    """Simulate the longitudinal proper response from one state.

    Args:
        speed_mps: ego speed at the start.
        lead_speed_mps: lead speed at the start.
        gap_m: gap at the start.
        braking_mps2: the braking b the ego applies after its response time.
        config: envelope parameters (rho_lon, a_bar, b_L).
        lead_brake_mps2: the lead's constant braking, in [0, b_L]; b_L when omitted.
        response_accel_mps2: ego acceleration during rho_lon, at most a_bar; a_bar if omitted.
        samples: number of uniform time samples (breakpoints are added).

    Returns:
        The gap over time, its minimum and its final value.
    """
    lead_brake = config.lead_max_brake_mps2 if lead_brake_mps2 is None else lead_brake_mps2
    accel = config.response_accel_mps2 if response_accel_mps2 is None else response_accel_mps2
    rho = config.response_time_lon_s
    # 1. Breakpoints: end of the response time, the ego's stop, the lead's stop.
    speed_after = speed_mps + accel * rho if accel >= 0.0 else max(0.0, speed_mps + accel * rho)
    ego_stop = rho + speed_after / braking_mps2
    lead_stop = lead_speed_mps / lead_brake if lead_brake > 0.0 else math.inf
    horizon = max(ego_stop, 1e-9)
    breaks = [t for t in (rho, lead_stop) if t < horizon]
    time = np.union1d(np.linspace(0.0, horizon, samples), np.asarray(breaks, dtype=np.float64))
    # 2. Ego: a_bar (or the given acceleration) during rho, then b until rest.
    in_response = np.minimum(time, rho)
    ego_distance, _ = _travel(in_response, speed_mps, accel)
    after = np.maximum(time - rho, 0.0)
    braking_distance, _ = _travel(after, speed_after, -braking_mps2)
    ego_position = ego_distance + braking_distance
    # 3. Lead: constant braking from the start until rest.
    lead_position, _ = _travel(time, lead_speed_mps, -lead_brake)
    gap = gap_m + lead_position - ego_position
    return LongitudinalResponse(
        time_s=time,
        gap_m=gap,
        min_gap_m=float(gap.min()),
        final_gap_m=float(gap[-1]),
        ego_stop_time_s=float(ego_stop),
    )


@dataclass(frozen=True)
class LateralResponse:
    """Lateral motion during the lateral proper response.

    Attributes:
        time_s: sample times, until the outward speed is cancelled.
        lateral_offset_m: e_y of the reference point at each time.
        min_clearance_left_m: smallest clearance of the footprint to the left edge.
        min_clearance_right_m: smallest clearance of the footprint to the right edge.
    """

    time_s: FloatArray
    lateral_offset_m: FloatArray
    min_clearance_left_m: float
    min_clearance_right_m: float

    @property
    def crossed_edge(self) -> bool:
        """True if the footprint reached beyond either lane edge (by more than rounding)."""
        return min(self.min_clearance_left_m, self.min_clearance_right_m) < -EDGE_TOLERANCE_M


def lateral_proper_response(
    *,
    lateral_offset_m: float,
    heading_error_rad: float,
    speed_mps: float,
    lane_width_m: float,
    lateral_response_mps2: float,
    config: EnvelopeConfig,
    samples: int = 2_001,
) -> LateralResponse:
    """Simulate the lateral proper response from one state.

    Args:
        lateral_offset_m: e_y at the start (+ left).
        heading_error_rad: e_psi at the start.
        speed_mps: ego speed, held during the lateral response.
        lane_width_m: lane width.
        lateral_response_mps2: a_y_resp, the lateral deceleration available.
        config: envelope parameters (rho_lat and the vehicle footprint).
        samples: number of uniform time samples (breakpoints are added).

    Returns:
        The offset over time and the footprint's smallest clearance to each edge.
    """
    rho = config.response_time_lat_s
    lateral_speed = speed_mps * math.sin(heading_error_rad)
    # 1. The outward speed persists for rho_lat, then decays at a_y_resp to zero.
    cancel_time = abs(lateral_speed) / lateral_response_mps2
    horizon = max(rho + cancel_time, 1e-9)
    time = np.union1d(np.linspace(0.0, horizon, samples), np.asarray([min(rho, horizon)]))
    toward = math.copysign(1.0, lateral_speed)
    in_response = np.minimum(time, rho)
    decaying = np.clip(time - rho, 0.0, cancel_time)
    speed_left = abs(lateral_speed) - lateral_response_mps2 * decaying
    travelled = abs(lateral_speed) * in_response + (abs(lateral_speed) + speed_left) * decaying / 2
    offset = lateral_offset_m + toward * travelled
    # 2. The footprint follows the heading the remaining lateral speed implies.
    if speed_mps > 0.0:
        sine = np.clip(toward * speed_left / speed_mps, -1.0, 1.0)
        heading = np.arcsin(sine)
    else:
        heading = np.full_like(time, heading_error_rad)
    reach = footprint_half_width_m(heading, config)
    clearance_left = 0.5 * lane_width_m - offset - reach
    clearance_right = 0.5 * lane_width_m + offset - reach
    return LateralResponse(
        time_s=time,
        lateral_offset_m=offset,
        min_clearance_left_m=float(clearance_left.min()),
        min_clearance_right_m=float(clearance_right.min()),
    )
