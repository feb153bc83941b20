"""U_lon: RSS distance with shared-budget braking and the observability margin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given

from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope
from vlm_case.envelope.longitudinal import (
    braking_capability_mps2,
    observability_margin_m,
    safe_distance_m,
)
from vlm_case.envelope.parameters import EnvelopeParameters

from .strategies import floats, friction_coeffs, lane_states, observabilities

CONFIG = EnvelopeConfig()
G = CONFIG.gravity_mps2


def _d_lon(state: LaneState, mu: float, o_f: float, config: EnvelopeConfig = CONFIG) -> float:
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(mu, o_f), config)
    return float(evaluation.d_lon_m)


@given(lane_states(), friction_coeffs, friction_coeffs, observabilities)
def test_safe_gap_never_shrinks_when_friction_falls(
    state: LaneState, mu_a: float, mu_b: float, o_f: float
) -> None:
    low, high = sorted((mu_a, mu_b))
    assert _d_lon(state, low, o_f) >= _d_lon(state, high, o_f) - 1e-9


@given(lane_states(), friction_coeffs, observabilities, observabilities)
def test_safe_gap_never_shrinks_when_observability_falls(
    state: LaneState, mu: float, o_a: float, o_b: float
) -> None:
    low, high = sorted((o_a, o_b))
    assert _d_lon(state, mu, low) >= _d_lon(state, mu, high) - 1e-9


@given(floats(0.0, 40.0), observabilities)
def test_observability_margin_grows_with_speed_and_blindness(speed: float, o_f: float) -> None:
    margin = observability_margin_m(speed, o_f, CONFIG)
    assert margin >= 0.0
    assert observability_margin_m(speed + 1.0, o_f, CONFIG) >= margin
    assert observability_margin_m(speed, 0.0, CONFIG) >= margin


@given(lane_states(), friction_coeffs)
def test_margin_vanishes_at_full_observability_recovering_nominal_rss(
    state: LaneState, mu: float
) -> None:
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(mu, 1.0))
    assert float(evaluation.observability_margin_m) == 0.0
    assert float(evaluation.d_lon_m) == pytest.approx(
        float(evaluation.rss_distance_m) + CONFIG.standstill_gap_m, abs=1e-12
    )


def test_margin_magnitude_matches_spec_at_90_kph() -> None:
    # The documented defaults give about +30 m at 90 km/h and o_f = 0.5.
    margin = observability_margin_m(25.0, 0.5, CONFIG)
    assert margin == pytest.approx((5.0 + 1.5 * 25.0) * math.sqrt(0.5))
    assert 29.0 < margin < 31.0


def test_paper_braking_on_a_straight_road_with_the_pure_circle() -> None:
    # With f_m = 1 and no curve the shared budget reduces to b(mu) = min(mu g, b_max).
    paper = dataclasses.replace(CONFIG, friction_margin=1.0, limit_braking_to_lead=False)
    for mu in (0.2, 0.4, 0.8, 1.0):
        assert braking_capability_mps2(20.0, 0.0, mu, paper) == pytest.approx(min(mu * G, 8.0))


def test_braking_is_capped_at_the_lead_braking_by_default() -> None:
    assert braking_capability_mps2(20.0, 0.0, 0.8, CONFIG) == pytest.approx(6.0)
    literal = dataclasses.replace(CONFIG, limit_braking_to_lead=False)
    assert braking_capability_mps2(20.0, 0.0, 0.8, literal) == pytest.approx(0.85 * 0.8 * G)


@given(floats(0.0, 40.0), friction_coeffs, floats(0.0, 0.02), floats(0.0, 0.02))
def test_curvature_ahead_leaves_less_braking_and_lengthens_the_gap(
    speed: float, mu: float, kappa_a: float, kappa_b: float
) -> None:
    gentle, sharp = sorted((kappa_a, kappa_b))
    b_gentle = braking_capability_mps2(speed, gentle, mu, CONFIG)
    b_sharp = braking_capability_mps2(speed, sharp, mu, CONFIG)
    assert b_sharp <= b_gentle + 1e-12
    gap_gentle = safe_distance_m(speed, 10.0, b_gentle, 1.0, CONFIG)
    gap_sharp = safe_distance_m(speed, 10.0, b_sharp, 1.0, CONFIG)
    assert gap_sharp >= gap_gentle - 1e-9


@given(floats(5.0, 30.0), friction_coeffs)
def test_braking_plus_curve_demand_fills_exactly_the_friction_circle(
    speed: float, mu: float
) -> None:
    # Choose a curve that uses half the budget laterally: the braking left is the rest.
    limit = CONFIG.friction_margin * mu * G
    kappa = 0.5 * limit / speed**2
    braking = braking_capability_mps2(speed, kappa, mu, CONFIG)
    expected = min(math.sqrt(limit**2 - (0.5 * limit) ** 2), 6.0)
    assert braking == pytest.approx(expected, rel=1e-12)
    assert braking**2 + (speed**2 * kappa) ** 2 <= limit**2 * (1 + 1e-12)


def test_curve_that_exhausts_the_budget_floors_the_braking() -> None:
    # 90 km/h on the 195.5 m arc on snow needs more lateral grip than f_m mu g.
    braking = braking_capability_mps2(25.0, 1 / 195.5, 0.2, CONFIG)
    assert braking == pytest.approx(CONFIG.braking_floor_mps2)


def test_standstill_behind_a_stopped_lead_needs_the_standstill_gap() -> None:
    state = LaneState(0.0, 0.0, 0.0, gap_m=3.5, lead_speed_mps=0.0)
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(0.8, 1.0))
    response_terms = 0.5 * 1.5 * 0.25 + (1.5 * 0.5) ** 2 / (2 * 6.0)
    assert float(evaluation.d_lon_m) == pytest.approx(3.0 + response_terms)
    assert bool(evaluation.in_lon)


def test_no_lead_means_the_longitudinal_set_always_holds() -> None:
    state = LaneState(0.0, 0.0, np.array([0.0, 20.0, 40.0]))
    evaluation = evaluate_envelope(state, Action(0.0, 0.0), EnvelopeParameters(0.2, 0.0))
    assert evaluation.in_lon.all()
    assert np.isinf(evaluation.lon_margin_m).all()


@given(lane_states(), friction_coeffs, observabilities)
def test_lead_faster_by_far_needs_only_margin_and_standstill(
    state: LaneState, mu: float, o_f: float
) -> None:
    # On a straight road a lead 60 m/s faster outruns any ego below 20 m/s, even on ice.
    fast = dataclasses.replace(
        state, lead_speed_mps=float(state.speed_mps) + 60.0, curvature_ahead_1pm=0.0
    )
    assume(float(fast.speed_mps) < 20.0)
    evaluation = evaluate_envelope(fast, Action(0.0, 0.0), EnvelopeParameters(mu, o_f))
    assert float(evaluation.rss_distance_m) == 0.0
    assert float(evaluation.d_lon_m) == pytest.approx(
        float(evaluation.observability_margin_m) + CONFIG.standstill_gap_m
    )
