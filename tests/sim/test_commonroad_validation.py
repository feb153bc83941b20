"""The plant against CommonRoad's own STD implementation (``commonroad-vehicle-models``).

Both integrate the same manoeuvres from the same state with the same inputs: CommonRoad's
``vehicle_dynamics_std`` with scipy's adaptive Runge-Kutta at tight tolerance, ours with its
1 ms steps (sub-stepped where the wheel mode is stiff). The actuator lags are not part of
STD, so the reference is wrapped in the same first-order lags; our plant is set to
CommonRoad's conventions for the comparison (fixed brake split T_sb, engine split T_se, no
traction control, no ABS). Mild manoeuvres (at most 70 % of mu g) are compared above 5 m/s,
hard ones (full pedal: the wheels lock, |slip| > 0.2) down to 3 m/s, where our slip floor
begins (CommonRoad's is 0.1 m/s). The project's own brake split, all-wheel drive, traction
control and ABS, which STD does not have, are checked against a fine-step reference in
``test_plant_integration``.

Stated tolerance over 4 s, mild manoeuvres: position 1e-6 m, speed 1e-6 m/s, yaw 1e-7 rad
(measured differences are about 1e-10: the two integrate the same equations).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from vehiclemodels.parameters_vehicle2 import parameters_vehicle2
from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std

from vlm_case.sim.plant import Plant
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import initial_state

OURS = dataclasses.replace(
    VehicleConfig(),
    brake_front_share=0.7,
    drive_front_share=0.0,
    traction_control=False,
    abs_enabled=False,
)
PERIOD_S = 0.05
DURATION_S = 4.0


def _commonroad_parameters(friction: float) -> object:
    p = parameters_vehicle2()
    p.a, p.b = OURS.cg_to_front_axle_m, OURS.cg_to_rear_axle_m
    p.m, p.I_z, p.h_s = OURS.mass_kg, OURS.yaw_inertia_kgm2, OURS.cg_height_m
    p.R_w, p.I_y_w = OURS.wheel_radius_m, OURS.wheel_inertia_kgm2
    p.T_sb, p.T_se = OURS.brake_front_share, OURS.drive_front_share
    p.steering.v_max, p.steering.v_min = OURS.steer_rate_max_radps, -OURS.steer_rate_max_radps
    p.tire.p_dx1 = p.tire.p_dy1 = friction
    return p


def _reference(speed_mps: float, steer_cmd: float, accel_cmd: float, friction: float) -> np.ndarray:
    """CommonRoad STD wrapped in our actuator lags, sampled every control period."""
    p = _commonroad_parameters(friction)

    def rhs(_: float, z: np.ndarray) -> list[float]:
        x = list(z[:9])
        accel = z[9]
        steer_rate = (steer_cmd - x[2]) / OURS.steer_time_constant_s
        steer_rate = min(max(steer_rate, -OURS.steer_rate_max_radps), OURS.steer_rate_max_radps)
        f = vehicle_dynamics_std(x, [steer_rate, accel], p)
        return [*f, (accel_cmd - accel) / OURS.accel_time_constant_s]

    start = initial_state(OURS, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=speed_mps)
    times = np.arange(0.0, DURATION_S + 1e-9, PERIOD_S)
    solution = solve_ivp(
        rhs, (0.0, DURATION_S), start, t_eval=times, rtol=1e-9, atol=1e-9, max_step=2e-3
    )
    assert solution.success
    return np.asarray(solution.y.T)


def _ours(speed_mps: float, steer_cmd: float, accel_cmd: float, friction: float) -> np.ndarray:
    plant = Plant(OURS, backend="compiled")
    plant.reset(initial_state(OURS, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=speed_mps))
    states = [plant.state_vector]
    for _ in range(round(DURATION_S / PERIOD_S)):
        plant.advance(steer_rad=steer_cmd, accel_mps2=accel_cmd, friction=friction)
        states.append(plant.state_vector)
    return np.asarray(states)


MANOEUVRES = {
    "straight braking": (25.0, 0.0, -0.7),
    "steady cornering": (18.0, 0.03, 0.0),
    "braking in a curve": (20.0, 0.03, -0.4),
}

HARD = {
    # name: (start speed, steer, accel command (m/s^2), friction): beyond the force peak.
    "full pedal, the front axle locks (dry)": (25.0, 0.0, -10.0, 0.8),
    "full pedal, both axles lock (snow)": (20.0, 0.0, -10.0, 0.2),
    "full pedal in a wet curve": (20.0, 0.01, -10.0, 0.4),
    "gentle stop into the low-speed range": (8.0, 0.0, -1.5, 0.8),
}


@pytest.mark.parametrize("friction", [0.2, 0.8])
@pytest.mark.parametrize("manoeuvre", list(MANOEUVRES))
def test_trajectories_match_commonroad_std(manoeuvre: str, friction: float) -> None:
    speed, steer, decel_share = MANOEUVRES[manoeuvre]
    accel = decel_share * friction * 9.81
    # On snow the same steering angle would demand far more than the grip: scale it to
    # roughly half the friction budget so the manoeuvre stays a manoeuvre, not a spin.
    steer = steer * friction / 0.8
    reference = _reference(speed, steer, accel, friction)
    ours = _ours(speed, steer, accel, friction)
    valid = reference[:, 3] > 5.0
    assert valid.sum() > 20
    position_error = np.hypot(*(ours[valid, :2] - reference[valid, :2]).T)
    assert position_error.max() < 1e-6
    assert np.abs(ours[valid, 3] - reference[valid, 3]).max() < 1e-6
    assert np.abs(ours[valid, 4] - reference[valid, 4]).max() < 1e-7
    # The manoeuvre did something: the car turned or slowed.
    assert abs(reference[valid][-1, 4]) > 0.05 or reference[valid][-1, 3] < speed - 2.0


def _slip(states: np.ndarray) -> np.ndarray:
    """Rear-axle slip (v - r omega) / v (both models define it so above 3 m/s)."""
    speed = states[:, 3] * np.cos(states[:, 6])
    return np.asarray((speed - OURS.wheel_radius_m * states[:, 8]) / speed)


@pytest.mark.parametrize("manoeuvre", list(HARD))
def test_lock_up_and_low_speed_match_commonroad_std(manoeuvre: str) -> None:
    # Down to 3 m/s, where our slip floor starts (CommonRoad's is 0.1 m/s); 1 ms steps
    # against CommonRoad's equations under scipy's adaptive RK45 at 1e-9.
    speed, steer, accel, friction = HARD[manoeuvre]
    reference = _reference(speed, steer, accel, friction)
    ours = _ours(speed, steer, accel, friction)
    valid = reference[:, 3] > 3.0
    assert valid.sum() > 10
    position_error = np.hypot(*(ours[valid, :2] - reference[valid, :2]).T)
    # Measured: at most 3.4e-6 m, 1.1e-6 m/s, 1.9e-6 rad and 3e-8 in slip.
    assert position_error.max() < 2e-5
    assert np.abs(ours[valid, 3] - reference[valid, 3]).max() < 1e-5
    assert np.abs(ours[valid, 4] - reference[valid, 4]).max() < 1e-5
    assert np.abs(_slip(ours[valid]) - _slip(reference[valid])).max() < 1e-6
    if accel <= -10.0:
        assert np.abs(_slip(reference[valid])).max() > 0.2  # beyond the force peak
