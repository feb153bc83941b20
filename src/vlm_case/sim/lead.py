"""The lead vehicle: a point on the ego's lane that follows a speed profile (SPEC §5).

Profiles: ``constant_speed`` (accelerate from rest at up to 4 m/s^2 to the lead speed, then
hold it) and ``brake_to_stop`` (the same, then a hard brake at 6 m/s^2 to a stop once the
lead reaches 40 % of the route). The lead's motion is exact for piecewise-constant
acceleration, so it needs no integrator.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from vlm_case.validation import require_in_range, require_non_negative, require_positive


class LeadProfile(enum.StrEnum):
    """How the lead drives."""

    CONSTANT_SPEED = "constant_speed"
    BRAKE_TO_STOP = "brake_to_stop"


@dataclass(frozen=True, slots=True)
class LeadParameters:
    """A lead vehicle's profile.

    Attributes:
        profile: constant speed, or brake to a stop at a trigger point.
        speed_mps: the speed the lead accelerates to and holds.
        accel_mps2: acceleration from rest (the paper's 4 m/s^2).
        brake_mps2: hard-brake deceleration (6 m/s^2, the envelope's b_L).
        brake_trigger_fraction: share of the route length at which braking starts.
        length_m: lead vehicle length (bumper-to-bumper gaps use it).
    """

    profile: LeadProfile = LeadProfile.CONSTANT_SPEED
    speed_mps: float = 20.0
    accel_mps2: float = 4.0
    brake_mps2: float = 6.0
    brake_trigger_fraction: float = 0.4
    length_m: float = 4.7

    def __post_init__(self) -> None:
        if not isinstance(self.profile, LeadProfile):
            raise ValueError(f"profile: expected one of {', '.join(LeadProfile)}")
        require_non_negative("speed_mps", self.speed_mps)
        require_positive("accel_mps2", self.accel_mps2)
        require_positive("brake_mps2", self.brake_mps2)
        require_in_range("brake_trigger_fraction", self.brake_trigger_fraction, 0.0, 1.0)
        require_positive("length_m", self.length_m)


class LeadVehicle:
    """The lead's arc length and speed along the course, advanced on the simulator clock."""

    def __init__(self, parameters: LeadParameters, start_s_m: float, brake_at_s_m: float) -> None:
        self.parameters = parameters
        self.s_m = start_s_m
        self.speed_mps = 0.0
        self.braking = False
        self._brake_at_s_m = brake_at_s_m

    @property
    def accel_mps2(self) -> float:
        """The acceleration the profile asks for now."""
        p = self.parameters
        if self.braking:
            return -p.brake_mps2 if self.speed_mps > 0.0 else 0.0
        return p.accel_mps2 if self.speed_mps < p.speed_mps else 0.0

    def advance(self, dt_s: float) -> None:
        """Move the lead on by ``dt_s`` exactly, splitting the step at each profile event.

        The events are reaching the cruise speed, passing the brake trigger and coming to rest.
        """
        p = self.parameters
        remaining = dt_s
        for _ in range(8):  # at most three events fit in one step; the cap guards round-off
            if remaining <= 1e-12:
                break
            if (
                p.profile is LeadProfile.BRAKE_TO_STOP
                and not self.braking
                and self.s_m >= self._brake_at_s_m - 1e-9
            ):
                self.braking = True
            accel = self.accel_mps2
            # Time until the next event changes the acceleration.
            if accel > 0.0:
                event = (p.speed_mps - self.speed_mps) / accel
            elif accel < 0.0:
                event = self.speed_mps / -accel
            else:
                event = math.inf
            if p.profile is LeadProfile.BRAKE_TO_STOP and not self.braking:
                to_trigger = self._time_to_cover(self._brake_at_s_m - self.s_m, accel)
                event = min(event, to_trigger)
            step = min(remaining, max(event, 0.0))
            self.s_m += self.speed_mps * step + 0.5 * accel * step**2
            self.speed_mps = max(0.0, self.speed_mps + accel * step)
            if accel > 0.0 and step == event:
                self.speed_mps = p.speed_mps  # land exactly on the cruise speed
            remaining -= step

    def _time_to_cover(self, distance_m: float, accel_mps2: float) -> float:
        """Time to travel ``distance_m`` from the current speed at a constant acceleration."""
        if distance_m <= 0.0:
            return 0.0
        v = self.speed_mps
        if accel_mps2 == 0.0:
            return distance_m / v if v > 0.0 else math.inf
        disc = v * v + 2.0 * accel_mps2 * distance_m
        if disc < 0.0:
            return math.inf
        return (-v + math.sqrt(disc)) / accel_mps2
