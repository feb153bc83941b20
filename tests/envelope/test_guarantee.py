"""The envelope's RSS guarantee, checked by simulating the proper response.

From any state inside the envelope, with the lead braking at up to b_L, the proper response
ends without collision, at standstill with a gap of at least d_stop, and without the
footprint crossing a lane edge.
"""

from __future__ import annotations

import dataclasses

from hypothesis import assume, given
from hypothesis import strategies as st

from vlm_case.envelope import (
    Action,
    EnvelopeConfig,
    LaneState,
    evaluate_envelope,
    lateral_proper_response,
    longitudinal_proper_response,
)
from vlm_case.envelope.parameters import EnvelopeParameters

from .strategies import actions, floats, lane_states, thetas

CONFIG = EnvelopeConfig()


@st.composite
def safe_following_states(draw: st.DrawFn) -> tuple[LaneState, EnvelopeParameters, float]:
    """A state whose gap is at least d_lon (often exactly d_lon, the tightest case)."""
    state = draw(lane_states())
    if draw(st.booleans()):
        # Leads at nearly the ego's speed are where the gap's minimum is hardest to place.
        near = max(0.0, float(state.speed_mps) + draw(floats(-3.0, 3.0)))
        state = dataclasses.replace(state, lead_speed_mps=near)
    # Good conditions (o_f = 1, high mu) leave no margin to hide a flaw in the RSS term.
    theta = draw(st.one_of(thetas, st.builds(EnvelopeParameters, floats(0.7, 1.0), st.just(1.0))))
    d_lon = float(evaluate_envelope(state, Action(0.0, 0.0), theta).d_lon_m)
    extra = draw(st.one_of(st.just(0.0), floats(0.0, 50.0)))
    return dataclasses.replace(state, gap_m=d_lon + extra), theta, d_lon


@given(safe_following_states(), floats(0.0, 1.0), floats(0.0, 1.0))
def test_longitudinal_proper_response_never_collides_and_keeps_the_standstill_gap(
    case: tuple[LaneState, EnvelopeParameters, float], lead_share: float, accel_share: float
) -> None:
    state, theta, _ = case
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), theta)
    assert bool(evaluation.in_lon)
    braking = float(evaluation.braking_mps2)
    # The proper response only holds while the curve leaves braking in the circle.
    assume(braking > CONFIG.braking_floor_mps2)
    # Any lead braking up to b_L; any ego acceleration up to a_bar during rho_lon.
    lead_brake = lead_share * CONFIG.lead_max_brake_mps2
    response_accel = -braking + accel_share * (CONFIG.response_accel_mps2 + braking)
    response = longitudinal_proper_response(
        speed_mps=float(state.speed_mps),
        lead_speed_mps=float(state.lead_speed_mps),
        gap_m=float(state.gap_m),
        braking_mps2=braking,
        config=CONFIG,
        lead_brake_mps2=lead_brake,
        response_accel_mps2=response_accel,
    )
    assert not response.collided
    assert response.min_gap_m >= CONFIG.standstill_gap_m - 1e-6
    assert response.final_gap_m >= CONFIG.standstill_gap_m - 1e-6


@given(lane_states(with_lead=False), actions, thetas)
def test_lateral_proper_response_stops_the_drift_before_the_lane_edge(
    state: LaneState, action: Action, theta: EnvelopeParameters
) -> None:
    evaluation = evaluate_envelope(state, action, theta)
    assume(bool(evaluation.in_lat))
    response = lateral_proper_response(
        lateral_offset_m=float(state.lateral_offset_m),
        heading_error_rad=float(state.heading_error_rad),
        speed_mps=float(state.speed_mps),
        lane_width_m=float(state.lane_width_m),
        lateral_response_mps2=float(evaluation.lateral_response_mps2),
        config=CONFIG,
    )
    assert not response.crossed_edge
    assert response.min_clearance_left_m >= -1e-9
    assert response.min_clearance_right_m >= -1e-9


def test_lateral_simulation_detects_a_drift_that_is_too_fast() -> None:
    # 25 m/s with 0.1 rad toward the left edge on snow: 2.5 m/s outward cannot be stopped.
    state = LaneState(0.0, 0.1, 25.0)
    theta = EnvelopeParameters(0.2, 1.0)
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), theta)
    assert not bool(evaluation.in_lat)
    response = lateral_proper_response(
        lateral_offset_m=0.0,
        heading_error_rad=0.1,
        speed_mps=25.0,
        lane_width_m=3.5,
        lateral_response_mps2=float(evaluation.lateral_response_mps2),
        config=CONFIG,
    )
    assert response.crossed_edge
    assert response.min_clearance_left_m < 0.0 <= response.min_clearance_right_m


def test_gap_below_d_lon_can_collide() -> None:
    # The simulation can fail: half of d_lon behind a lead braking at b_L on a wet road.
    state = LaneState(0.0, 0.0, 25.0, gap_m=1.0, lead_speed_mps=25.0)
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(0.4, 1.0))
    response = longitudinal_proper_response(
        speed_mps=25.0,
        lead_speed_mps=25.0,
        gap_m=0.5 * float(evaluation.d_lon_m),
        braking_mps2=float(evaluation.braking_mps2),
        config=CONFIG,
    )
    assert response.collided


def test_literal_braking_above_the_lead_braking_breaks_the_guarantee() -> None:
    """Why ``limit_braking_to_lead`` defaults to True.

    With b > b_L the relative speed reverses while both brake, and the gap's minimum comes
    before the final stop, which is what the RSS formula measures.
    """
    literal = dataclasses.replace(CONFIG, friction_margin=1.0, limit_braking_to_lead=False)
    theta = EnvelopeParameters(1.0, 1.0)  # b = min(mu g, b_max) = 8 > b_L = 6
    probe = LaneState(0.0, 0.0, 40.0, gap_m=0.0, lead_speed_mps=40.5)
    d_lon = float(evaluate_envelope(probe, Action(0.0, 0.0), theta, literal).d_lon_m)
    state = dataclasses.replace(probe, gap_m=d_lon)
    literal_eval = evaluate_envelope(state, Action(0.0, 0.0), theta, literal)
    assert bool(literal_eval.in_lon)
    response = longitudinal_proper_response(
        speed_mps=40.0,
        lead_speed_mps=40.5,
        gap_m=d_lon,
        braking_mps2=float(literal_eval.braking_mps2),
        config=literal,
    )
    assert response.final_gap_m >= literal.standstill_gap_m  # the formula's view: fine
    assert response.collided  # ... but the gap closed before the stop
    # The default cap makes the same state unsafe (it needs a longer gap).
    capped = dataclasses.replace(literal, limit_braking_to_lead=True)
    assert not bool(evaluate_envelope(state, Action(0.0, 0.0), theta, capped).in_lon)
