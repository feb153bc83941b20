"""The plant's 1 ms step against the same equations integrated at a fine step (0.02 ms).

The wheel-speed mode is stiff (a time constant of about 0.2 ms at the 3 m/s slip floor): a
plain 1 ms RK4 step is unstable on it below about 6 m/s, and while the car's motion hardly
changed, the low-speed slip that traction control and ABS read was wrong (coasting at 5 m/s,
rear wheel: +0.0014 instead of -0.0009). The plant splits a step into sub-steps where the
mode is stiff; these tests hold it to a reference that takes plain RK4 steps of 0.02 ms
(|lambda| dt below 0.15 everywhere), on manoeuvres the CommonRoad cross-check cannot cover:
the project's own brake split, all-wheel drive, traction control and ABS, hard braking to
lock and to standstill.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import casadi as ca
import numpy as np
import pytest

from vlm_case.sim.integrator import RK4_STIFFNESS_LIMIT, build_stepper, wheel_stiffness_per_s
from vlm_case.sim.plant import Plant
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import STATE_NAMES, initial_state

PERIOD_S = 0.05
FINE_STEP_S = 2e-5
DEFAULT = VehicleConfig()
WITH_ABS = dataclasses.replace(DEFAULT, abs_enabled=True)
SPEED = STATE_NAMES.index("speed_mps")
WHEELS = [STATE_NAMES.index(n) for n in ("front_wheel_speed_radps", "rear_wheel_speed_radps")]


@cache
def _fine(parameters: VehicleConfig) -> ca.Function:
    step = build_stepper(parameters, FINE_STEP_S, round(PERIOD_S / FINE_STEP_S), adaptive=False)
    from vlm_case.sim.plant import compile_stepper

    return compile_stepper(step)


def _trajectories(
    parameters: VehicleConfig,
    speed_mps: float,
    steer_rad: float,
    accel_mps2: float,
    friction: float,
    duration_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    start = initial_state(parameters, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=speed_mps)
    plant = Plant(parameters)
    plant.reset(start)
    fine = _fine(parameters)
    ours, reference = [start], [start]
    state = start
    for _ in range(round(duration_s / PERIOD_S)):
        plant.advance(steer_rad=steer_rad, accel_mps2=accel_mps2, friction=friction)
        state = np.asarray(fine(state, [steer_rad, accel_mps2], friction)).ravel()
        ours.append(plant.state_vector)
        reference.append(state)
    return np.asarray(ours), np.asarray(reference)


def _slip(parameters: VehicleConfig, states: np.ndarray) -> np.ndarray:
    """Longitudinal slip of both axles as the plant defines it (straight driving)."""
    speed = states[:, SPEED] * np.cos(states[:, 6])
    floored = np.maximum(speed, parameters.slip_speed_floor_mps)
    slip = (speed[:, None] - parameters.wheel_radius_m * states[:, WHEELS]) / floored[:, None]
    return np.asarray(slip)


MANOEUVRES = {
    # name: (vehicle, start speed, steer, accel command, friction, duration)
    "coasting at 5 m/s": (DEFAULT, 5.0, 0.0, 0.0, 0.8, 2.0),
    "coasting at 2 m/s": (DEFAULT, 2.0, 0.0, 0.0, 0.8, 2.0),
    "gentle stop from 5 m/s": (DEFAULT, 5.0, 0.0, -2.0, 0.8, 4.0),
    "EBD hard stop on dry to standstill": (DEFAULT, 20.0, 0.0, -7.5, 0.8, 5.0),
    "EBD full pedal on snow, wheels lock": (DEFAULT, 20.0, 0.0, -10.0, 0.2, 3.0),
    "ABS full pedal on snow to standstill": (WITH_ABS, 12.0, 0.0, -10.0, 0.2, 8.0),
    "AWD launch on snow with traction control": (DEFAULT, 0.0, 0.0, 4.0, 0.2, 5.0),
    "braking in a wet curve": (DEFAULT, 15.0, 0.04, -3.0, 0.4, 4.0),
}


@pytest.mark.parametrize("name", list(MANOEUVRES))
def test_the_1_ms_plant_follows_the_fine_step_reference(name: str) -> None:
    parameters, speed, steer, accel, friction, duration = MANOEUVRES[name]
    ours, reference = _trajectories(parameters, speed, steer, accel, friction, duration)
    # Measured here: at most 1.9e-6 m, 2.7e-7 m/s and a slip difference of 2.5e-8.
    position_error = np.hypot(*(ours[:, :2] - reference[:, :2]).T)
    assert position_error.max() < 1e-4, name
    assert np.abs(ours[:, SPEED] - reference[:, SPEED]).max() < 1e-5
    # The slip the slip controllers read (a plain 1 ms step had it 2e-3 off at 5 m/s).
    moving = reference[:, SPEED] > 0.5
    slip_error = np.abs(_slip(parameters, ours) - _slip(parameters, reference))[moving]
    assert slip_error.max() < 1e-5, name


def test_the_manoeuvres_reach_the_regimes_they_name() -> None:
    _, reference = _trajectories(*MANOEUVRES["EBD full pedal on snow, wheels lock"])
    assert np.abs(_slip(DEFAULT, reference)).max() > 0.2  # deep into the lock-up
    _, stopped = _trajectories(*MANOEUVRES["EBD hard stop on dry to standstill"])
    assert stopped[-1, SPEED] < 0.05
    _, launched = _trajectories(*MANOEUVRES["AWD launch on snow with traction control"])
    assert launched[-1, SPEED] > 5.0


def test_the_wheel_mode_is_as_stiff_as_documented_and_each_step_stays_stable() -> None:
    state = ca.SX.sym("x", len(STATE_NAMES))
    command = ca.SX.sym("u", 2)
    friction = ca.SX.sym("mu")
    rate = ca.Function(
        "k", [state, command, friction], [wheel_stiffness_per_s(state, command, friction, DEFAULT)]
    )
    stiffness = {
        speed: float(
            rate(initial_state(DEFAULT, x_m=0, y_m=0, yaw_rad=0, speed_mps=speed), [0, 0], 0.8)
        )
        for speed in (1.0, 3.0, 5.0, 10.0)
    }
    # At or below the 3 m/s slip floor: about 5,400 1/s (lambda dt -5.4 at 1 ms, beyond
    # RK4's -2.785); it falls as 1/v above the floor.
    assert 5000.0 < stiffness[3.0] < 6000.0
    assert stiffness[1.0] == pytest.approx(stiffness[3.0], rel=1e-6)
    assert stiffness[5.0] == pytest.approx(stiffness[3.0] * 3.0 / 5.0, rel=0.02)
    assert stiffness[10.0] * 1e-3 < RK4_STIFFNESS_LIMIT < stiffness[5.0] * 1e-3


def test_plants_share_a_stepper_but_not_a_state() -> None:
    # The stepper is built once per process for a vehicle and step; each plant keeps its own
    # buffers, so advancing one leaves another where it was, and a state read after an
    # advance or a reset is the new one.
    first, second = Plant(), Plant()
    assert first._stepper is second._stepper
    start = initial_state(DEFAULT, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=10.0)
    first.reset(start)
    second.reset(start)
    before = second.state
    for _ in range(10):
        moved = first.advance(steer_rad=0.02, accel_mps2=1.0, friction=0.8)
    assert moved == first.state
    assert moved.x_m > 4.0
    assert moved.speed_mps > 10.0
    assert second.state == before
    np.testing.assert_array_equal(second.state_vector, start)
    second.advance(steer_rad=0.0, accel_mps2=0.0, friction=0.8)
    assert second.state != before
    first.reset(start)
    assert first.state.x_m == 0.0
    assert first.state.speed_mps == 10.0
    other = Plant(WITH_ABS)
    assert other._stepper is not first._stepper
