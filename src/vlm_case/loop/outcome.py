"""Outcome labels and the termination rules (one label per run).

A run's outcome: a lane departure is the yawed footprint crossing a lane
edge. The paper ends a failed run later, when the vehicle (its reference point) has left the
lane or its heading error is past the limit, and reports the boundary clearance reached by
then (its failed runs average negative clearances). :func:`paper_failure` states that rule;
the loop keeps driving a failed run, for at most ``LoopConfig.failure_overrun_s``, until it
fires, so the clearance metric is measured where the paper measures it and the failure is
also counted the paper's way (``paper_outcome``).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class Outcome(enum.StrEnum):
    """How a run ended."""

    SUCCESS = "success"
    LANE_DEPARTURE = "lane_departure"
    HEADING_ERROR = "heading_error"
    UNSAFE_STOP = "unsafe_stop"
    COLLISION = "collision"
    TIMEOUT = "timeout"
    CONTROLLER_FAULT = "controller_fault"


HEADING_LIMIT_RAD = 0.5
"""|e_psi| beyond this is a spin or loss of control."""

AT_REST_MPS = 0.05
"""Speeds below this count as standing still."""


@dataclass(frozen=True, slots=True)
class StepFacts:
    """What the termination rules look at after one control period."""

    footprint_clearance_m: float
    heading_error_rad: float
    lateral_offset_m: float
    lane_width_m: float
    gap_m: float
    ego_speed_mps: float
    lead_speed_mps: float
    lead_stopping: bool
    on_route: bool
    route_completed: bool


def classify_step(facts: StepFacts, standstill_gap_m: float) -> Outcome | None:
    """The outcome this step ends the run with, or None to continue.

    Order matters where two rules fire at once: a collision outranks a lane departure
    (the gap closed), which outranks a heading error (the car was already off the lane).
    """
    if math.isfinite(facts.gap_m) and facts.gap_m <= 0.0:
        return Outcome.COLLISION
    if facts.footprint_clearance_m < 0.0:
        return Outcome.LANE_DEPARTURE
    if abs(facts.heading_error_rad) > HEADING_LIMIT_RAD:
        return Outcome.HEADING_ERROR
    at_rest = facts.ego_speed_mps < AT_REST_MPS
    if at_rest and math.isfinite(facts.gap_m) and facts.gap_m < standstill_gap_m:
        return Outcome.UNSAFE_STOP
    if facts.lead_stopping and at_rest and facts.lead_speed_mps < AT_REST_MPS and facts.on_route:
        return Outcome.SUCCESS  # stopped on the route behind the stopped lead, gap >= d_stop
    if facts.route_completed:
        return Outcome.SUCCESS
    return None


def paper_failure(facts: StepFacts) -> Outcome | None:
    """The failure the paper would end a run with at this step, or None.

    A collision; a lane departure once the vehicle's reference point is past the lane edge
    (|e_y| >= w / 2, a boundary clearance of -w_v / 2); a heading error past the limit.
    Whichever comes first during a failed run's overrun is its ``paper_outcome``.
    """
    if math.isfinite(facts.gap_m) and facts.gap_m <= 0.0:
        return Outcome.COLLISION
    if abs(facts.lateral_offset_m) >= 0.5 * facts.lane_width_m:
        return Outcome.LANE_DEPARTURE
    if abs(facts.heading_error_rad) > HEADING_LIMIT_RAD:
        return Outcome.HEADING_ERROR
    return None


OVERRUN_OUTCOMES = frozenset({Outcome.LANE_DEPARTURE, Outcome.HEADING_ERROR})
"""Failures after which the loop drives on until :func:`paper_failure` fires."""
