"""The RSS distance cross-checked against ad-rss, an independent C++ implementation.

ad-rss (Intel/CARLA, LGPL-2.1) is a test-only dependency. With o_f = 1 the envelope's d_lon
is the RSS same-direction safe distance plus the standstill gap, which ad-rss calls
``min_longitudinal_safety_distance``; the two must agree to 1e-6 m.
"""

from __future__ import annotations

import dataclasses
import platform
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope
from vlm_case.envelope.parameters import EnvelopeParameters

from .strategies import floats

if platform.system() != "Linux" or platform.machine() != "x86_64":  # no wheels elsewhere
    pytest.skip("ad-rss ships wheels for Linux x86-64 only", allow_module_level=True)

import ad_rss as ad  # required on Linux x86-64: part of the test extra

AD_RSS_PRECISION_M = float(ad.physics.Distance.cPrecisionValue)
"""ad-rss compares distances with this precision (1e-3 m): a raw RSS distance within it
of zero counts as zero there and is not floored, so such cases are compared to it."""


def _object_state(
    speed_mps: float, accel_max: float, brake_min: float, brake_max: float, config: EnvelopeConfig
) -> Any:
    state = ad.rss.core.RelativeObjectState()
    state.object_type = ad.rss.world.ObjectType.OtherVehicle
    dynamics = state.dynamics
    dynamics.alpha_lon.accel_max = accel_max
    dynamics.alpha_lon.brake_min = -brake_min  # ad-rss 5 writes decelerations as negatives
    dynamics.alpha_lon.brake_min_correct = -brake_min
    dynamics.alpha_lon.brake_max = -brake_max
    dynamics.alpha_lat.accel_max = 0.2
    dynamics.alpha_lat.brake_min = -0.8
    dynamics.response_time = config.response_time_lon_s
    dynamics.max_speed_on_acceleration = 100.0
    dynamics.min_longitudinal_safety_distance = config.standstill_gap_m
    settings = dynamics.unstructured_settings
    settings.pedestrian_turning_radius = 2.0
    settings.drive_away_max_angle = 2.4
    settings.vehicle_yaw_rate_change = 0.3
    settings.vehicle_min_radius = 3.5
    settings.vehicle_trajectory_calculation_step = 0.2
    for name in dir(settings):
        if name.endswith("_steps"):
            setattr(settings, name, 3)
    unstructured = state.unstructured_object_state
    unstructured.yaw = 0.0
    unstructured.dimension.length = config.vehicle_length_m
    unstructured.dimension.width = config.vehicle_width_m
    unstructured.yaw_rate = 0.0
    unstructured.center_point.x = 0.0
    unstructured.center_point.y = 0.0
    unstructured.steering_angle = 0.0
    unstructured.speed_range.minimum = -100.0
    unstructured.speed_range.maximum = 100.0
    structured = state.structured_object_state
    structured.velocity.speed_lon_min = speed_mps
    structured.velocity.speed_lon_max = speed_mps
    structured.velocity.speed_lat_min = 0.0
    structured.velocity.speed_lat_max = 0.0
    structured.is_in_correct_lane = True
    structured.distance_to_enter_intersection = 1000.0
    structured.distance_to_leave_intersection = 1000.0
    return state


def ad_rss_distance_m(
    speed_mps: float, lead_speed_mps: float, braking_mps2: float, config: EnvelopeConfig
) -> float:
    """ad-rss's safe same-direction distance for the ego following the lead."""
    lead = _object_state(
        lead_speed_mps, 3.0, 0.5 * config.lead_max_brake_mps2, config.lead_max_brake_mps2, config
    )
    ego = _object_state(
        speed_mps,
        config.response_accel_mps2,
        braking_mps2,
        max(braking_mps2, config.max_brake_mps2),
        config,
    )
    distance = ad.physics.Distance(0.0)
    ok = ad.rss.structured.calculateSafeLongitudinalDistanceSameDirection(lead, ego, distance)
    assert ok, "ad-rss rejected its input"
    return float(distance.mDistance)


def magnitudes(high: float) -> st.SearchStrategy[float]:
    """Zero or a value well above ad-rss's input precision (it rounds below ~1e-3)."""
    return st.one_of(st.just(0.0), floats(0.01, high))


@given(
    magnitudes(45.0),
    magnitudes(45.0),
    floats(0.05, 1.0),
    floats(0.0, 0.02),
    floats(0.1, 2.0),
    magnitudes(3.0),
    floats(2.0, 10.0),
)
def test_d_lon_at_full_observability_matches_ad_rss(
    speed: float,
    lead_speed: float,
    mu: float,
    kappa: float,
    rho: float,
    a_bar: float,
    b_lead: float,
) -> None:
    config = dataclasses.replace(
        EnvelopeConfig(),
        response_time_lon_s=rho,
        response_accel_mps2=a_bar,
        lead_max_brake_mps2=b_lead,
    )
    state = LaneState(
        0.0, 0.0, speed, gap_m=0.0, lead_speed_mps=lead_speed, curvature_ahead_1pm=kappa
    )
    ours = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(mu, 1.0), config)
    theirs = ad_rss_distance_m(speed, lead_speed, float(ours.braking_mps2), config)
    tolerance = 1e-6
    if float(ours.rss_distance_m) == 0.0:
        tolerance = AD_RSS_PRECISION_M  # ad-rss's own precision when the lead outruns us
    assert float(ours.d_lon_m) == pytest.approx(theirs, abs=tolerance)


def test_known_value_at_90_kph_on_snow() -> None:
    config = EnvelopeConfig()
    state = LaneState(0.0, 0.0, 25.0, gap_m=0.0, lead_speed_mps=25.0)
    ours = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(0.2, 1.0), config)
    b = 0.85 * 0.2 * 9.81
    by_hand = 25 * 0.5 + 0.5 * 1.5 * 0.25 + (25 + 0.75) ** 2 / (2 * b) - 25**2 / 12 + 3.0
    assert float(ours.d_lon_m) == pytest.approx(by_hand, rel=1e-12)
    assert ad_rss_distance_m(25.0, 25.0, b, config) == pytest.approx(by_hand, abs=1e-6)
