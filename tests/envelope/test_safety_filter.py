"""The safety filter returns the closest action in U_safe, and the input when it is safe."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope, filter_action
from vlm_case.envelope.parameters import EnvelopeParameters

from .strategies import actions, floats, lane_states, thetas

CONFIG = EnvelopeConfig()


def _safe_gap(state: LaneState, theta: EnvelopeParameters, extra_m: float) -> LaneState:
    d_lon = float(evaluate_envelope(state, Action(0.0, 0.0), theta).d_lon_m)
    return dataclasses.replace(state, gap_m=d_lon + extra_m)


@given(lane_states(), actions, thetas, floats(0.0, 30.0))
def test_filtered_action_is_always_in_the_envelope_when_one_exists(
    state: LaneState, desired: Action, theta: EnvelopeParameters, extra: float
) -> None:
    state = _safe_gap(state, theta, extra)
    result = filter_action(state, desired, theta)
    assume(result.feasible)
    filtered = evaluate_envelope(state, Action(result.accel_mps2, result.steer_rad), theta)
    assert bool(filtered.in_envelope), result.reason


moderate_states = st.builds(
    LaneState,
    lateral_offset_m=floats(-0.5, 0.5),
    heading_error_rad=floats(-0.05, 0.05),
    speed_mps=floats(2.0, 30.0),
)
gentle_actions = st.builds(Action, floats(-2.0, 1.0), floats(-0.01, 0.01))


@given(st.one_of(lane_states(), moderate_states), st.one_of(actions, gentle_actions), thetas)
def test_safe_input_passes_through_unchanged(
    state: LaneState, desired: Action, theta: EnvelopeParameters
) -> None:
    assume(bool(evaluate_envelope(state, desired, theta).in_envelope))
    result = filter_action(state, desired, theta)
    assert not result.modified
    assert result.feasible
    assert result.accel_mps2 == float(desired.accel_mps2)
    assert result.steer_rad == float(desired.steer_rad)


@given(moderate_states, actions, st.builds(EnvelopeParameters, floats(0.2, 1.0), floats(0, 1)))
def test_filtered_action_is_the_closest_safe_action(
    state: LaneState, desired: Action, theta: EnvelopeParameters
) -> None:
    speed = float(state.speed_mps)
    result = filter_action(state, desired, theta)
    assume(result.feasible and result.modified)
    # Brute force: a grid over (a, a_y) in the envelope, measured in m/s^2 as the filter does.
    gain = speed**2 / CONFIG.wheelbase_m
    limit = CONFIG.friction_margin * theta.friction_coeff * CONFIG.gravity_mps2
    grid = np.linspace(-limit, limit, 241)
    accel, lat = (values.ravel() for values in np.meshgrid(grid, grid))
    steer = np.arctan(lat / gain)
    candidates = dataclasses.replace(
        state,
        **{
            name: np.broadcast_to(getattr(state, name), accel.shape)
            for name in state.__dataclass_fields__
        },
    )
    inside = evaluate_envelope(candidates, Action(accel, steer), theta).in_envelope
    assume(inside.any())
    want_lat = gain * math.tan(float(desired.steer_rad))
    want_accel = float(desired.accel_mps2)
    best = np.min(np.hypot(accel[inside] - want_accel, lat[inside] - want_lat))
    got = math.hypot(result.accel_mps2 - want_accel, gain * math.tan(result.steer_rad) - want_lat)
    assert got <= best + 1e-9


def test_gap_already_too_short_brakes_as_the_proper_response() -> None:
    state = LaneState(0.0, 0.0, 25.0, gap_m=20.0, lead_speed_mps=20.0)
    theta = EnvelopeParameters(0.4, 0.5)
    result = filter_action(state, Action(1.0, 0.0), theta)
    assert not result.feasible
    assert result.modified
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), theta)
    assert result.accel_mps2 == pytest.approx(-float(evaluation.braking_mps2))
    assert "proper-response" in result.reason


def test_braking_is_limited_when_the_car_drifts_toward_the_edge() -> None:
    # Drifting right on a wet road: full braking would leave too little grip to stop the drift.
    state = LaneState(-0.3, -0.03, 22.0)
    theta = EnvelopeParameters(0.4, 1.0)
    desired = Action(-3.3, 0.0)
    assert not bool(evaluate_envelope(state, desired, theta).in_lat)
    result = filter_action(state, desired, theta)
    assert result.feasible
    assert -3.3 < result.accel_mps2 < 0.0
    assert bool(evaluate_envelope(state, Action(result.accel_mps2, 0.0), theta).in_lat)


def test_oversteer_on_snow_is_pulled_back_inside_the_circle() -> None:
    state = LaneState(0.0, 0.0, 20.0)
    theta = EnvelopeParameters(0.2, 1.0)
    result = filter_action(state, Action(0.0, 0.05), theta)
    assert result.modified
    used = evaluate_envelope(state, Action(result.accel_mps2, result.steer_rad), theta)
    assert float(used.friction_usage) == pytest.approx(1.0)
    assert 0.0 < result.steer_rad < 0.05
