"""The lead's speed profiles and road friction along the course."""

from __future__ import annotations

import pytest

from vlm_case.sim.friction import FrictionProfile
from vlm_case.sim.lead import LeadBrakeModel, LeadProfile, LeadSpec, LeadVehicle
from vlm_case.validation import ConfigError


def test_constant_speed_lead_accelerates_at_4_mps2_then_holds() -> None:
    lead = LeadVehicle(LeadSpec(speed_mps=20.0), start_s_m=0.0, brake_at_s_m=1e9)
    for _ in range(50):  # 2.5 s
        lead.advance(0.05)
    assert lead.speed_mps == pytest.approx(10.0)
    assert lead.s_m == pytest.approx(0.5 * 4.0 * 2.5**2)
    for _ in range(100):
        lead.advance(0.05)
    assert lead.speed_mps == pytest.approx(20.0)
    assert lead.s_m == pytest.approx(50.0 + 20.0 * 2.5)  # the 5 s ramp covers 50 m, then cruise


def test_brake_to_stop_brakes_at_6_mps2_once_past_the_trigger() -> None:
    parameters = LeadSpec(profile=LeadProfile.BRAKE_TO_STOP, speed_mps=20.0)
    lead = LeadVehicle(parameters, start_s_m=0.0, brake_at_s_m=200.0)
    while not lead.braking:
        lead.advance(0.05)
    assert lead.speed_mps < 20.0  # braking began inside the step that passed the trigger
    while lead.speed_mps > 0.0:
        lead.advance(0.05)
    # The brake starts exactly at the trigger: the stop is v^2 / (2 b) beyond it.
    assert lead.s_m == pytest.approx(200.0 + 20.0**2 / 12.0, abs=1e-9)
    stopped_at = lead.s_m
    lead.advance(1.0)
    assert lead.s_m == stopped_at  # stays stopped


def test_friction_profile_with_a_wet_patch() -> None:
    profile = FrictionProfile((0.0, 400.0, 450.0), (0.8, 0.4, 0.8))
    assert profile.at(0.0) == 0.8
    assert profile.at(399.9) == 0.8
    assert profile.at(400.0) == 0.4
    assert profile.at(449.9) == 0.4
    assert profile.at(1e6) == 0.8
    assert FrictionProfile.uniform(0.2).at(-5.0) == 0.2


@pytest.mark.parametrize(
    ("starts", "values", "message"),
    [
        ((), (), "same, >0 length"),
        ((0.0, 10.0), (0.8,), "same, >0 length"),
        ((0.0,), (0.0,), r"values\[0\]"),
        ((10.0, 5.0), (0.8, 0.4), "must increase"),
        ((5.0,), (0.8,), "begin at or before 0"),
    ],
)
def test_bad_friction_profiles_are_rejected(
    starts: tuple[float, ...], values: tuple[float, ...], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        FrictionProfile(starts, values)


def test_bad_lead_parameters_are_rejected() -> None:
    with pytest.raises(ValueError, match="speed_mps"):
        LeadSpec(speed_mps=-1.0)
    with pytest.raises(ValueError, match="brake_trigger_fraction"):
        LeadSpec(brake_trigger_fraction=1.5)


def _stop_on(friction: float, model: LeadBrakeModel) -> tuple[float, float]:
    """Hard-brake from 25 m/s on a uniform road: (largest deceleration, stopping distance)."""
    parameters = LeadSpec(profile=LeadProfile.BRAKE_TO_STOP, speed_mps=25.0, brake_model=model)
    road = FrictionProfile.uniform(friction)
    lead = LeadVehicle(parameters, start_s_m=0.0, brake_at_s_m=300.0, friction=road.at)
    decelerations = []
    while not lead.braking:
        lead.advance(0.05)
    start, previous = lead.s_m, lead.speed_mps
    while lead.speed_mps > 0.0:
        lead.advance(0.05)
        decelerations.append((previous - lead.speed_mps) / 0.05)
        previous = lead.speed_mps
    return max(decelerations), lead.s_m - start


def test_on_snow_the_lead_brakes_at_most_at_its_friction_limit() -> None:
    limit = 0.95 * 0.2 * 9.81  # 1.86 m/s^2: the commanded 6 m/s^2 is not there to have
    hardest, distance = _stop_on(0.2, LeadBrakeModel.FRICTION_LIMITED)
    assert hardest <= limit + 1e-9
    assert hardest == pytest.approx(limit, rel=1e-6)
    assert distance > 25.0**2 / (2 * limit) * 0.95  # about three times the ideal stop
    ideal_hardest, ideal_distance = _stop_on(0.2, LeadBrakeModel.IDEAL)
    assert ideal_hardest == pytest.approx(6.0)
    assert ideal_distance < distance / 3.0
    # On dry the road allows more than it asks: the commanded 6 m/s^2.
    assert _stop_on(0.8, LeadBrakeModel.FRICTION_LIMITED)[0] == pytest.approx(6.0)


def test_the_lead_accelerates_within_its_grip_too() -> None:
    road = FrictionProfile.uniform(0.2)
    lead = LeadVehicle(LeadSpec(speed_mps=20.0), 0.0, 1e9, friction=road.at)
    lead.advance(1.0)
    assert lead.speed_mps == pytest.approx(0.95 * 0.2 * 9.81)  # not the commanded 4 m/s^2
