"""The lead vehicle: a point on the ego's lane that follows a speed profile.

Profiles: ``constant_speed`` (accelerate from rest at up to 4 m/s^2 to the lead speed, then
hold it) and ``brake_to_stop`` (the same, then a hard brake commanded at 6 m/s^2 to a stop
once the lead reaches 40 % of the route).

The lead is a car on the same road: by default (``brake_model: friction_limited``) what it
achieves is bounded by the friction under it, |a| <= eta mu(s) g, with eta = 0.95 (a car
with ABS reaches 0.9-1.0 of mu g), both braking and accelerating. On snow (mu 0.2) its
"hard brake to a stop" is 1.86 m/s^2, as for a physical lead in CARLA. ``ideal`` brakes and
accelerates as commanded on any surface: a stress test, named as such in the scenario id.

The lead's motion is exact for piecewise-constant acceleration, so it needs no integrator
(the friction is read at the start of each event-free stretch of a step).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.validation import non_negative, positive, settings, within


class LeadProfile(enum.StrEnum):
    """How the lead drives."""

    CONSTANT_SPEED = "constant_speed"
    BRAKE_TO_STOP = "brake_to_stop"


class LeadBrakeModel(enum.StrEnum):
    """Whether the road bounds what the lead achieves."""

    FRICTION_LIMITED = "friction_limited"  # |a| <= eta mu g: a car on the same road
    IDEAL = "ideal"  # as commanded on any surface (a stress test)


@settings
class LeadSpec:
    """A lead vehicle's profile.

    Attributes:
        profile: constant speed, or brake to a stop at a trigger point.
        speed_mps: the speed the lead accelerates to and holds.
        accel_mps2: acceleration from rest (the paper's 4 m/s^2).
        brake_mps2: the hard brake it commands (6 m/s^2, the envelope's b_L).
        brake_trigger_fraction: share of the route length at which braking starts.
        length_m: lead vehicle length (bumper-to-bumper gaps use it).
        brake_model: friction-limited (default) or ideal.
        friction_efficiency: eta, the share of mu g the friction-limited lead reaches.
    """

    profile: LeadProfile = LeadProfile.CONSTANT_SPEED
    speed_mps: float = non_negative(20.0)
    accel_mps2: float = positive(4.0)
    brake_mps2: float = positive(6.0)
    brake_trigger_fraction: float = within(0.4, 0.0, 1.0)
    length_m: float = positive(4.7)
    brake_model: LeadBrakeModel = LeadBrakeModel.FRICTION_LIMITED
    friction_efficiency: float = within(0.95, 0.0, 1.0, low_inclusive=False)

    def __post_init__(self) -> None:
        if not isinstance(self.profile, LeadProfile):
            raise ValueError(f"profile: expected one of {', '.join(LeadProfile)}")
        if not isinstance(self.brake_model, LeadBrakeModel):
            raise ValueError(f"brake_model: expected one of {', '.join(LeadBrakeModel)}")


def _uniform_dry(s_m: float) -> float:
    del s_m
    return 0.8


class LeadVehicle:
    """The lead's arc length and speed along the course, advanced on the simulator clock.

    Args:
        parameters: its profile.
        start_s_m: where it starts (course arc length of its centre).
        brake_at_s_m: where a ``brake_to_stop`` profile starts braking.
        friction: road friction at a course arc length (the scenario's profile; a dry
            road, mu 0.8, if omitted).
    """

    def __init__(
        self,
        parameters: LeadSpec,
        start_s_m: float,
        brake_at_s_m: float,
        friction: Callable[[float], float] = _uniform_dry,
    ) -> None:
        self.parameters = parameters
        self.s_m = start_s_m
        self.speed_mps = 0.0
        self.braking = False
        self._brake_at_s_m = brake_at_s_m
        self._friction = friction

    @property
    def grip_limit_mps2(self) -> float:
        """The largest |acceleration| the road under the lead allows (inf when ideal)."""
        p = self.parameters
        if p.brake_model is LeadBrakeModel.IDEAL:
            return math.inf
        return p.friction_efficiency * self._friction(self.s_m) * GRAVITY_MPS2

    @property
    def accel_mps2(self) -> float:
        """The acceleration the lead achieves now: the profile's, bounded by its grip."""
        p = self.parameters
        if self.braking:
            return -min(p.brake_mps2, self.grip_limit_mps2) if self.speed_mps > 0.0 else 0.0
        if self.speed_mps < p.speed_mps:
            return min(p.accel_mps2, self.grip_limit_mps2)
        return 0.0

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
