"""Curves beyond the horizon: the curve-speed profile, and the cars that keep under it.

A long straight before a snowy curve defeated the 4 s horizon: CASE-MPC began braking
80-87 m before a 194 m arc at 90 km/h and entered above the arc's friction-limited speed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from vlm_case.config import VlmCaseConfig
from vlm_case.control.config import ControllerConfig
from vlm_case.control.mpc.config import MpcConfig
from vlm_case.envelope.anticipation import curve_speed_profile_mps, speed_limit_at_mps
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.episode.compose import run_episode
from vlm_case.loop.outcome import Outcome
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.route import Route, route_from_samples

ENVELOPE = EnvelopeConfig()
SNOW_BUDGET = 0.85 * 0.2 * 9.81  # f_m mu g
RADIUS_M, STRAIGHT_M, ARC_M = 195.0, 400.0, 300.0


def straight_then_arc(sign: float, spacing_m: float = 0.5) -> Route:
    """400 m of straight, a 300 m arc of 195 m radius (left for +1, right for -1), 300 m."""
    s = np.arange(0.0, STRAIGHT_M + ARC_M + 300.0 + 1e-9, spacing_m)
    curvature = np.where((s >= STRAIGHT_M) & (s < STRAIGHT_M + ARC_M), sign / RADIUS_M, 0.0)
    heading = np.concatenate([[0.0], np.cumsum(curvature[:-1] * spacing_m)])
    x, y = np.zeros_like(s), np.zeros_like(s)
    for i in range(1, len(s)):  # exact along each sample's arc
        k, h = curvature[i - 1], heading[i - 1]
        along = spacing_m if k == 0.0 else math.sin(k * spacing_m) / k
        across = 0.0 if k == 0.0 else (1.0 - math.cos(k * spacing_m)) / k
        x[i] = x[i - 1] + along * math.cos(h) - across * math.sin(h)
        y[i] = y[i - 1] + along * math.sin(h) + across * math.cos(h)
    samples = {
        "s_m": s,
        "x_m": x,
        "y_m": y,
        "heading_rad": heading,
        "curvature_1pm": curvature,
        "lane_width_m": np.full_like(s, 3.5),
    }
    return route_from_samples("straight-then-arc", samples)


def test_the_profile_brakes_to_each_curve_at_its_limit() -> None:
    preview_s = np.arange(0.0, 301.0, 5.0)
    curvature = np.where(preview_s >= 200.0, 1.0 / RADIUS_M, 0.0)
    profile = curve_speed_profile_mps(preview_s, curvature, 0.2, ENVELOPE)
    curve_speed = math.sqrt(SNOW_BUDGET * RADIUS_M)  # 18.0 m/s, 65 km/h
    on_arc = preview_s >= 200.0
    assert np.allclose(profile[on_arc], curve_speed)
    # On the straight: braking at 80 % of the budget, v^2 = v_c^2 + 2 (0.8 f_m mu g) d,
    # reaching the curve speed one sample (5 m) before the arc, where its lateral demand
    # begins.
    before = preview_s <= 195.0
    distance = 195.0 - preview_s[before]
    expected = np.sqrt(curve_speed**2 + 2.0 * 0.8 * SNOW_BUDGET * distance)
    assert np.allclose(profile[before], expected)
    # Between samples v^2 is linear (constant braking).
    midway = speed_limit_at_mps(2.5, preview_s, profile)
    assert midway**2 == pytest.approx(0.5 * (profile[0] ** 2 + profile[1] ** 2))


@given(
    curvature=st.lists(st.floats(-0.05, 0.05), min_size=10, max_size=60),
    low=st.floats(0.05, 1.0),
    high=st.floats(0.05, 1.0),
)
@example(curvature=[0.0] * 9 + [0.05], low=0.05, high=0.05000000000000001)
def test_less_grip_never_allows_more_speed(curvature: list[float], low: float, high: float) -> None:
    low, high = min(low, high), max(low, high)
    preview_s = 5.0 * np.arange(len(curvature))
    slow = curve_speed_profile_mps(preview_s, curvature, low, ENVELOPE)
    fast = curve_speed_profile_mps(preview_s, curvature, high, ENVELOPE)
    # Up to rounding: where a curve takes the whole budget, the braking left beside it is
    # sqrt(b^2 - a_y^2) of two nearly equal numbers, whose rounding error reaches about
    # sqrt(machine epsilon) (1.5e-8) of the speed; two frictions one ulp apart (the example)
    # then differ by 1e-8 m/s either way.
    assert np.all(slow <= fast * (1.0 + 1e-7) + 1e-9)
    # Braking from any sample at the profile's share of the budget reaches the next.
    braking = 0.8 * 0.85 * low * 9.81
    assert np.all(np.diff(slow**2) >= -2.0 * braking * 5.0 - 1e-6)


@pytest.mark.parametrize("sign", [1.0, -1.0], ids=["left-hand", "right-hand"])
@pytest.mark.parametrize("controller", ["case-mpc", "pure-pursuit+filter"])
def test_the_car_slows_before_a_snowy_curve_beyond_its_horizon(
    controller: str, sign: float
) -> None:
    route = straight_then_arc(sign)
    config = VlmCaseConfig(controller=ControllerConfig(name=controller))
    scenario = paper_scenario("town04", "N3", 90.0)  # snow, ego target 90 km/h
    arc_start = route.route_start_s_m + STRAIGHT_M
    limit_kph = 3.6 * math.sqrt(SNOW_BUDGET * RADIUS_M)  # 64.9 km/h
    for seed in (0, 1, 2):
        result = run_episode(scenario, config=config, route=route, seed=seed)
        log = result.log
        entry = int(np.searchsorted(log["s_m"], arc_start))
        assert 3.6 * log["speed_mps"][:entry].max() > 80.0  # it drove fast on the straight
        assert 3.6 * log["speed_mps"][entry] <= limit_kph, (controller, sign, seed)
        assert result.outcome is Outcome.SUCCESS


def test_without_anticipation_the_mpc_enters_too_fast() -> None:
    # The same course with the profile switched off: the hole this closes.
    route = straight_then_arc(1.0)
    mpc = MpcConfig(anticipation=False)
    config = VlmCaseConfig(controller=ControllerConfig(name="case-mpc", mpc=mpc))
    result = run_episode(paper_scenario("town04", "N3", 90.0), config=config, route=route)
    entry = int(np.searchsorted(result.log["s_m"], route.route_start_s_m + STRAIGHT_M))
    assert 3.6 * result.log["speed_mps"][entry] > 3.6 * math.sqrt(SNOW_BUDGET * RADIUS_M)
