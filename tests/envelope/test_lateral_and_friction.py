"""U_fric and U_lat: the shared friction budget and the lateral RSS rule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given

from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope
from vlm_case.envelope.parameters import EnvelopeParameters

from .strategies import actions, floats, friction_coeffs, lane_states, observabilities

CONFIG = EnvelopeConfig()
G = CONFIG.gravity_mps2


def test_lane_frame_sign_convention() -> None:
    # e_y > 0 is left of the centre: the left clearance shrinks, the right one grows.
    state = LaneState(lateral_offset_m=0.3, heading_error_rad=0.0, speed_mps=10.0)
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(0.8, 1.0))
    assert float(evaluation.clearance_left_m) == pytest.approx(0.5)
    assert float(evaluation.clearance_right_m) == pytest.approx(1.1)
    # A counter-clockwise heading error drifts the car to the left.
    drifting = LaneState(lateral_offset_m=0.0, heading_error_rad=0.05, speed_mps=20.0)
    evaluation = evaluate_envelope(drifting, Action(0.0, 0.0), EnvelopeParameters(0.8, 1.0))
    assert float(evaluation.outward_speed_left_mps) == pytest.approx(20.0 * math.sin(0.05))
    assert float(evaluation.outward_speed_right_mps) == 0.0
    assert float(evaluation.drift_right_m) == 0.0
    assert float(evaluation.drift_left_m) > 0.0


def test_centred_straight_car_has_the_spec_clearance() -> None:
    # The documented clearance: (3.5 - 1.9) / 2 = 0.8 m on each side at the lane centre.
    evaluation = evaluate_envelope(LaneState(0.0, 0.0, 25.0), Action(0.0, 0.0), (0.8, 1.0))
    assert float(evaluation.clearance_left_m) == pytest.approx(0.8)
    assert float(evaluation.clearance_right_m) == pytest.approx(0.8)


@given(floats(-0.5, 0.5), floats(0.0, 0.5))
def test_yawing_swings_the_corners_outward(e_psi: float, extra: float) -> None:
    straight = evaluate_envelope(LaneState(0.0, 0.0, 0.0), Action(0.0, 0.0), (0.8, 1.0))
    yawed = evaluate_envelope(
        LaneState(0.0, math.copysign(abs(e_psi) + extra, e_psi), 0.0), Action(0.0, 0.0), (0.8, 1.0)
    )
    assert float(yawed.footprint_half_width_m) >= float(straight.footprint_half_width_m) - 1e-12


@given(lane_states(), friction_coeffs, floats(0.0, 8.0), floats(0.0, 8.0))
def test_harder_braking_shrinks_lateral_response_and_lengthens_the_drift(
    state: LaneState, mu: float, brake_a: float, brake_b: float
) -> None:
    gentle, hard = sorted((brake_a, brake_b))
    theta = EnvelopeParameters(mu, 1.0)
    soft = evaluate_envelope(state, Action(-gentle, 0.0), theta)
    firm = evaluate_envelope(state, Action(-hard, 0.0), theta)
    assert float(firm.lateral_response_mps2) <= float(soft.lateral_response_mps2) + 1e-12
    assert float(firm.drift_left_m) >= float(soft.drift_left_m) - 1e-12
    assert float(firm.drift_right_m) >= float(soft.drift_right_m) - 1e-12


def test_coupling_is_strict_when_drifting_with_grip_left() -> None:
    state = LaneState(0.2, -0.04, 20.0)  # drifting right
    theta = EnvelopeParameters(0.4, 1.0)
    coast = evaluate_envelope(state, Action(0.0, 0.0), theta)
    brake = evaluate_envelope(state, Action(-3.0, 0.0), theta)
    limit = CONFIG.friction_margin * 0.4 * G
    assert float(coast.lateral_response_mps2) == pytest.approx(limit)
    assert float(brake.lateral_response_mps2) == pytest.approx(math.sqrt(limit**2 - 9.0))
    assert float(brake.drift_right_m) > float(coast.drift_right_m)


@given(floats(1.0, 40.0), floats(-0.5, 0.5), friction_coeffs)
def test_steering_uses_the_same_budget_as_braking(speed: float, steer: float, mu: float) -> None:
    # At a fixed steer, more braking always uses more of the circle: they share one budget.
    theta = EnvelopeParameters(mu, 1.0)
    state = LaneState(0.0, 0.0, speed)
    coasting = evaluate_envelope(state, Action(0.0, steer), theta)
    braking = evaluate_envelope(state, Action(-2.0, steer), theta)
    expected_lateral = speed**2 * math.tan(steer) / CONFIG.wheelbase_m
    assert float(coasting.lateral_accel_mps2) == pytest.approx(expected_lateral)
    assert float(braking.friction_usage) > float(coasting.friction_usage)
    expected_usage = math.hypot(2.0, expected_lateral) / (CONFIG.friction_margin * mu * G)
    assert float(braking.friction_usage) == pytest.approx(expected_usage)


@given(lane_states(), actions, friction_coeffs, friction_coeffs, observabilities, observabilities)
def test_envelope_shrinks_monotonically_as_mu_or_observability_fall(
    state: LaneState,
    action: Action,
    mu_a: float,
    mu_b: float,
    o_a: float,
    o_b: float,
) -> None:
    mu_low, mu_high = sorted((mu_a, mu_b))
    o_low, o_high = sorted((o_a, o_b))
    tight = evaluate_envelope(state, action, EnvelopeParameters(mu_low, o_low))
    loose = evaluate_envelope(state, action, EnvelopeParameters(mu_high, o_high))
    for name in ("in_friction", "in_lon", "in_lat", "in_envelope"):
        if bool(getattr(tight, name)):
            assert bool(getattr(loose, name)), name
    for margin in ("friction_margin_mps2", "lon_margin_m", "lat_margin_left_m"):
        assert float(getattr(loose, margin)) >= float(getattr(tight, margin)) - 1e-9, margin


def test_vectorised_evaluation_matches_scalar_calls() -> None:
    rng = np.random.default_rng(7)
    n = 64
    state = LaneState(
        lateral_offset_m=rng.uniform(-0.8, 0.8, n),
        heading_error_rad=rng.uniform(-0.3, 0.3, n),
        speed_mps=rng.uniform(0, 40, n),
        gap_m=rng.uniform(0, 300, n),
        lead_speed_mps=rng.uniform(0, 40, n),
        curvature_ahead_1pm=rng.uniform(0, 0.02, n),
    )
    action = Action(rng.uniform(-8, 3, n), rng.uniform(-0.5, 0.5, n))
    mu, o_f = rng.uniform(0.05, 1.0, n), rng.uniform(0.0, 1.0, n)
    batch = evaluate_envelope(state, action, (mu, o_f))
    for i in range(0, n, 9):
        single = evaluate_envelope(
            LaneState(
                *(np.broadcast_to(getattr(state, f), (n,))[i] for f in state.__dataclass_fields__)
            ),
            Action(np.asarray(action.accel_mps2)[i], np.asarray(action.steer_rad)[i]),
            EnvelopeParameters(float(mu[i]), float(o_f[i])),
        )
        assert float(single.d_lon_m) == pytest.approx(float(batch.d_lon_m[i]))
        assert bool(single.in_envelope) == bool(batch.in_envelope[i])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("speed_mps", -1.0, "speed_mps: must be >= 0"),
        ("speed_mps", float("nan"), "speed_mps: contains NaN"),
        ("gap_m", -0.1, "gap_m: must be >= 0"),
        ("lane_width_m", 0.0, "lane_width_m: must be > 0"),
        ("lead_speed_mps", float("inf"), "lead_speed_mps: must be finite"),
        ("heading_error_rad", float("nan"), "heading_error_rad: contains NaN"),
    ],
)
def test_bad_states_are_rejected_naming_the_field(field: str, value: float, message: str) -> None:
    kwargs = {"lateral_offset_m": 0.0, "heading_error_rad": 0.0, "speed_mps": 10.0, field: value}
    with pytest.raises(ValueError, match=message):
        LaneState(**kwargs)


@pytest.mark.parametrize(
    ("theta", "message"),
    [
        ((0.0, 0.5), "friction_coeff"),
        ((1.2, 0.5), "friction_coeff"),
        ((0.5, -0.1), "observability"),
        ((0.5, 1.1), "observability"),
        ((float("nan"), 0.5), "friction_coeff"),
    ],
)
def test_bad_theta_is_rejected_naming_the_field(theta: tuple[float, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        EnvelopeParameters(*theta)
    with pytest.raises(ValueError, match=message):
        evaluate_envelope(LaneState(0.0, 0.0, 1.0), Action(0.0, 0.0), theta)


def test_bad_actions_are_rejected() -> None:
    with pytest.raises(ValueError, match="accel_mps2: contains NaN"):
        Action(float("nan"), 0.0)
    with pytest.raises(ValueError, match="steer_rad"):
        Action(0.0, 2.0)


def test_at_rest_the_lateral_rule_is_the_static_clearance() -> None:
    evaluation = evaluate_envelope(LaneState(0.79, 0.0, 0.0), Action(0.0, 0.0), (0.8, 1.0))
    assert bool(evaluation.in_lat)
    outside = evaluate_envelope(LaneState(0.81, 0.0, 0.0), Action(0.0, 0.0), (0.8, 1.0))
    assert not bool(outside.in_lat)
    assert float(outside.lat_margin_left_m) == pytest.approx(-0.01)
