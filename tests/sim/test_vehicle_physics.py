"""Physics of the plant: friction-limited braking and cornering emerge from the tyres."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vlm_case.control.pure_pursuit.config import PurePursuitConfig
from vlm_case.control.pure_pursuit.controller import SpeedPI, lookahead_m, pure_pursuit_steer_rad
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.lateral import footprint_half_width_m
from vlm_case.sim.plant import Plant
from vlm_case.sim.route import load_route
from vlm_case.validation import InvalidInputError
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import initial_state

G = 9.81
START_SPEED_MPS = 25.0  # 90 km/h


def _brake_to_stop(
    plant: Plant, accel_cmd: float, friction: float, steer: float = 0.0
) -> dict[str, float]:
    plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=START_SPEED_MPS))
    time_s, max_yaw, locked = 0.0, 0.0, False
    while plant.state.speed_mps > 0.01 and time_s < 120.0:
        state = plant.advance(steer_rad=steer, accel_mps2=accel_cmd, friction=friction)
        time_s += plant.period_s
        max_yaw = max(max_yaw, abs(state.yaw_rad))
        locked |= state.front_wheel_speed_radps == 0.0 and state.speed_mps > 5.0
    final = plant.state
    return {"distance": math.hypot(final.x_m, final.y_m), "max_yaw": max_yaw, "locked": locked}


@pytest.mark.parametrize("friction", [0.2, 0.4, 0.8])
def test_braking_at_mu_g_stops_in_the_friction_limited_distance(friction: float) -> None:
    plant = Plant()
    result = _brake_to_stop(plant, -friction * G, friction)
    # v^2 / (2 mu g), plus the distance covered while the 0.2 s actuator lag builds up.
    expected = START_SPEED_MPS**2 / (2 * friction * G) + START_SPEED_MPS * 0.2
    assert result["distance"] == pytest.approx(expected, rel=0.10)
    assert not result["locked"]


@pytest.mark.parametrize("friction", [0.2, 0.4, 0.8])
def test_full_pedal_with_abs_stops_near_the_friction_limit(friction: float) -> None:
    plant = Plant(dataclasses.replace(VehicleConfig(), abs_enabled=True))
    result = _brake_to_stop(plant, -10.0, friction)
    expected = START_SPEED_MPS**2 / (2 * friction * G) + START_SPEED_MPS * 0.2
    assert result["distance"] == pytest.approx(expected, rel=0.10)


@pytest.mark.parametrize("friction", [0.2, 0.8])
def test_full_pedal_without_abs_locks_the_wheels_and_stops_later(friction: float) -> None:
    locked = _brake_to_stop(Plant(), -10.0, friction)
    with_abs = _brake_to_stop(
        Plant(dataclasses.replace(VehicleConfig(), abs_enabled=True)), -10.0, friction
    )
    assert locked["locked"]
    assert not with_abs["locked"]
    assert locked["distance"] > 1.2 * with_abs["distance"]


def _steering_authority(accel_cmd: float, friction: float) -> float:
    """How much the heading depends on the steer: |dyaw(+d) - dyaw(-d)| / 2 over 0.7 s.

    The car brakes straight for 0.8 s (the wheels lock if they are going to), then steers
    with a wheel angle asking 40 % of the friction budget at 90 km/h. A locked car may still
    rotate (it is unstable), but the rotation no longer follows the wheel.
    """
    steer = math.atan(0.4 * friction * G * 2.875 / START_SPEED_MPS**2)
    turns = []
    for sign in (1.0, -1.0):
        plant = Plant()
        plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=25.0))
        for _ in range(16):
            onset = plant.advance(steer_rad=0.0, accel_mps2=accel_cmd, friction=friction)
        for _ in range(14):
            state = plant.advance(steer_rad=sign * steer, accel_mps2=accel_cmd, friction=friction)
        turns.append(state.yaw_rad - onset.yaw_rad)
    return abs(turns[0] - turns[1]) / 2.0


@pytest.mark.parametrize("friction", [0.2, 0.8])
def test_locked_wheels_lose_lateral_control(friction: float) -> None:
    rolling = _steering_authority(-0.3 * friction * G, friction)
    locked = _steering_authority(-10.0, friction)
    assert rolling > 0.01
    assert locked < 0.1 * rolling


def _drive_town03(speed_kph: float, friction: float) -> tuple[float, float]:
    """Constant speed along Town03 with pure pursuit; returns (min clearance, s at exit)."""
    route = load_route("town03")
    controller = PurePursuitConfig()
    envelope = EnvelopeConfig()
    plant = Plant()
    target = speed_kph / 3.6
    s = route.route_start_s_m + 100.0  # on the straight before the arcs
    x, y = route.position_at(s)
    plant.reset(
        initial_state(
            plant.parameters,
            x_m=float(x),
            y_m=float(y),
            yaw_rad=float(route.heading_at(s)),
            speed_mps=target,
        )
    )
    speed_loop = SpeedPI(controller, plant.period_s)
    min_clearance = math.inf
    while s < route.route_end_s_m:
        state = plant.state
        pose = route.project(state.x_m, state.y_m, state.yaw_rad, s_hint_m=s)
        s = pose.s_m
        reach = float(footprint_half_width_m(pose.heading_error_rad, envelope))
        clearance = 0.5 * float(route.lane_width_at(s)) - abs(pose.lateral_offset_m) - reach
        min_clearance = min(min_clearance, clearance)
        if clearance < 0.0:
            return min_clearance, s - route.route_start_s_m
        tx, ty = route.position_at(s + lookahead_m(state.speed_mps, controller))
        steer = pure_pursuit_steer_rad(
            state.x_m, state.y_m, state.yaw_rad, float(tx), float(ty), controller
        )
        plant.advance(
            steer_rad=steer,
            accel_mps2=speed_loop.accel_mps2(target, state.speed_mps),
            friction=friction,
        )
    return min_clearance, math.inf


def test_snow_cornering_holds_the_lane_at_35_kph_on_the_tightest_arc() -> None:
    clearance, exit_s = _drive_town03(35.0, 0.2)
    assert exit_s == math.inf
    assert clearance > 0.0


def test_snow_cornering_leaves_the_lane_at_50_kph() -> None:
    clearance, exit_s = _drive_town03(50.0, 0.2)
    assert clearance < 0.0
    assert 206.0 < exit_s < 280.0  # on (or just off the end of) the 61.9 m arc


def test_dry_road_holds_50_kph_on_the_same_arc() -> None:
    clearance, exit_s = _drive_town03(50.0, 0.8)
    assert exit_s == math.inf
    assert clearance > 0.3


def test_halving_the_step_changes_the_trajectory_little() -> None:
    def run(dt_s: float) -> np.ndarray:
        plant = Plant(dt_s=dt_s, backend="interpreted")
        plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=20.0))
        for k in range(80):
            plant.advance(
                steer_rad=0.04 if k < 40 else -0.02,
                accel_mps2=-2.0 if k > 20 else 1.0,
                friction=0.4,
            )
        return plant.state_vector

    coarse, fine = run(0.002), run(0.001)
    assert np.hypot(*(coarse[:2] - fine[:2])) < 1e-3
    assert abs(coarse[3] - fine[3]) < 1e-4
    assert abs(coarse[4] - fine[4]) < 1e-4


def test_starting_from_rest_is_stable() -> None:
    plant = Plant()
    plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=0.0))
    for _ in range(100):
        state = plant.advance(steer_rad=0.0, accel_mps2=3.0, friction=0.2)
    assert 0.0 < state.speed_mps < 5.0 * 3.0 + 1e-9
    assert np.isfinite(plant.state_vector).all()
    assert abs(state.y_m) < 0.05


def test_nan_commands_are_never_integrated() -> None:
    plant = Plant()
    plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=10.0))
    before = plant.state_vector
    with pytest.raises(InvalidInputError, match="finite"):
        plant.advance(steer_rad=float("nan"), accel_mps2=0.0, friction=0.8)
    np.testing.assert_array_equal(plant.state_vector, before)
    with pytest.raises(ValueError, match="friction"):
        plant.advance(steer_rad=0.0, accel_mps2=0.0, friction=0.0)


@pytest.fixture(scope="module")
def shared_plant() -> Plant:
    return Plant()


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    friction=st.floats(-6.0, math.log10(1.2)).map(lambda exponent: 10.0**exponent),
    start_mps=st.sampled_from([0.0, 0.05, 0.3, 5.0, 25.0]),
    accel_cmd=st.floats(-10.0, 4.0),
    seconds=st.sampled_from([0.5, 2.0, 5.0]),
)
def test_the_road_bounds_how_fast_the_speed_changes_at_every_friction(
    shared_plant: Plant, friction: float, start_mps: float, accel_cmd: float, seconds: float
) -> None:
    """Whatever is commanded, the speed changes no faster than the road allows, |dv| <=
    mu g t, down to mu = 1e-6 (where the kinematic model near standstill once moved a car
    from rest at the commanded 4 m/s^2), from rest and at speed."""
    plant = shared_plant
    plant.reset(initial_state(plant.parameters, x_m=0, y_m=0, yaw_rad=0, speed_mps=start_mps))
    steps = round(seconds / plant.period_s)
    for _ in range(steps):
        plant.advance(steer_rad=0.0, accel_mps2=accel_cmd, friction=friction)
    change_mps = abs(plant.state.speed_mps - start_mps)
    assert change_mps <= friction * G * seconds * 1.001 + 1e-9
