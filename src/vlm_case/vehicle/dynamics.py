"""The ego plant's equations: a dynamic single-track model with combined-slip tyres.

The equations are CommonRoad's single-track drift model (STD: Althoff & Würsching,
"CommonRoad: Vehicle Models", 2020): body velocity, yaw rate, side slip and two wheel speeds,
Pacejka combined-slip tyres whose peak is the road friction ``mu``, and static load transfer.
Unlike the plain single-track model, where mu only scales a linear cornering stiffness and
cancels out of the limits, here a low mu lowers the force a tyre can reach: a car that carries
too much speed into a snowy curve slides out, braking and steering share one grip.

Added around those equations (each a parameter):

* first-order actuator lags: acceleration (T = 0.2 s) and steering (T = 0.05 s, rate-limited);
* the commanded acceleration becomes drive torque (all-wheel drive, 55/45) or brake torque
  (split by axle load, i.e. electronic brake-force distribution, about 70/30 at -8 m/s^2 on
  dry; or a fixed split), with traction control on the drive torque and an optional,
  idealised ABS that releases the brake past the peak of the force-slip curve;
* load transfer from the lagged acceleration; slip (v - r omega) / max(v, 3 m/s), the
  denominator floored as in CommonRoad (there at 0.1 m/s) so the low-speed slip stays
  finite; no reversing (speed and wheel speeds stay >= 0, the car never moves backwards);
* a drive force that fades out over the last 2 m/s below the top speed.

Below 0.2 m/s the model blends into the kinematic single-track model as CommonRoad does.
:func:`dynamics` is the right-hand side, in CasADi; :mod:`vlm_case.sim.integrator` integrates
it (RK4 at 1 kHz, split where the wheel-speed mode is stiff). The tyre, slip and load formulas
are those of :mod:`vlm_case.vehicle.tyres` and :mod:`vlm_case.vehicle.axles`, which the
friction estimate shares.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from vlm_case.casadi_ops import CASADI
from vlm_case.constants import GRAVITY_MPS2
from vlm_case.vehicle.axles import (
    axle_loads_n,
    brake_front_share,
    longitudinal_slip,
    slip_angles_rad,
    wheel_ground_speeds_mps,
)
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.tyres import (
    lateral_force_combined,
    lateral_force_pure,
    longitudinal_force_combined,
    longitudinal_force_pure,
    peak_slip,
)

TOP_SPEED_BAND_MPS = 2.0
"""The drive force fades to zero over this speed band below the vehicle's top speed."""

Pair = tuple[Any, Any]
"""A quantity of the front and the rear axle."""


def _ramp_down(excess: Any, band: Any) -> Any:
    """1 below zero excess, 0 beyond ``band``, linear between (a slip controller's gain)."""
    return ca.fmin(ca.fmax(1.0 - excess / band, 0.0), 1.0)


def _actuator_rates(state: Any, command: Any, p: VehicleConfig) -> Pair:
    """Rate-limited first-order steering and first-order acceleration: (d steer, d accel)."""
    steer, speed, accel = state[2], state[3], state[9]
    steer_cmd, accel_cmd = command[0], command[1]
    steer_target = ca.fmin(ca.fmax(steer_cmd, -p.steer_max_rad), p.steer_max_rad)
    steer_rate = ca.fmin(
        ca.fmax((steer_target - steer) / p.steer_time_constant_s, -p.steer_rate_max_radps),
        p.steer_rate_max_radps,
    )
    # The drive fades out over the last TOP_SPEED_BAND_MPS below the top speed.
    drive_limit = p.accel_max_mps2 * _ramp_down(
        speed - (p.top_speed_mps - TOP_SPEED_BAND_MPS), TOP_SPEED_BAND_MPS
    )
    accel_target = ca.fmin(ca.fmax(accel_cmd, -p.brake_max_mps2), drive_limit)
    return steer_rate, (accel_target - accel) / p.accel_time_constant_s


def _slips(state: Any, p: VehicleConfig) -> tuple[Pair, Pair, Pair]:
    """Longitudinal slips, slip angles and wheel ground speeds (denominators floored for low
    speeds; no slip angle below half the kinematic blend speed)."""
    steer, speed, yaw_rate, beta, omega_f, omega_r = (state[i] for i in (2, 3, 5, 6, 7, 8))
    moving = speed > 0.5 * p.kinematic_blend_speed_mps
    safe_speed = ca.fmax(speed, 0.5 * p.kinematic_blend_speed_mps)
    lateral = speed * ca.sin(beta)
    forward = safe_speed * ca.cos(beta)
    alpha_f, alpha_r = slip_angles_rad(lateral, yaw_rate, forward, steer, p, CASADI)
    alphas = (ca.if_else(moving, alpha_f, 0.0), ca.if_else(moving, alpha_r, 0.0))
    ground_f, ground_r = wheel_ground_speeds_mps(speed, beta, yaw_rate, steer, p, CASADI)
    grounds = (ca.fmax(0.0, ground_f), ca.fmax(0.0, ground_r))
    floor = p.slip_speed_floor_mps
    slips = (
        longitudinal_slip(grounds[0], omega_f, p, floor, CASADI),
        longitudinal_slip(grounds[1], omega_r, p, floor, CASADI),
    )
    return slips, alphas, grounds


def _tyre_forces(
    slips: Pair, alphas: Pair, loads: Pair, friction: Any, p: VehicleConfig
) -> tuple[Pair, Pair]:
    """Combined-slip tyre forces with the road friction as peak factor: (F_x, F_y) per axle."""
    tyre = p.tyre
    forces_x, forces_y = [], []
    for slip, alpha, load in zip(slips, alphas, loads, strict=True):
        fx0 = longitudinal_force_pure(slip, load, friction, tyre, CASADI)
        fy0 = lateral_force_pure(alpha, load, friction, tyre, CASADI)
        forces_x.append(longitudinal_force_combined(slip, alpha, fx0, tyre, CASADI))
        forces_y.append(lateral_force_combined(slip, alpha, friction, load, fy0, tyre, CASADI))
    return (forces_x[0], forces_x[1]), (forces_y[0], forces_y[1])


def _wheel_torques(
    accel: Any, slips: Pair, front_load_n: Any, friction: Any, p: VehicleConfig
) -> tuple[Pair, Pair]:
    """The acceleration as drive torque (with traction control) or brake torque (split by
    axle load, with the optional ABS): (drive, brake) torques per axle."""
    total_torque = p.mass_kg * p.wheel_radius_m * accel
    drive = ca.fmax(total_torque, 0.0)
    brake = ca.fmin(total_torque, 0.0)
    drive_f, drive_r = p.drive_front_share * drive, (1.0 - p.drive_front_share) * drive
    front_share = brake_front_share(front_load_n, p)
    brake_f, brake_r = front_share * brake, (1.0 - front_share) * brake
    slip_f, slip_r = slips
    if p.traction_control:
        drive_f = drive_f * _ramp_down(-slip_f - p.traction_slip_threshold, p.slip_control_band)
        drive_r = drive_r * _ramp_down(-slip_r - p.traction_slip_threshold, p.slip_control_band)
    if p.abs_enabled:
        # An idealised ABS: brake torque is released as the slip passes the peak of the
        # road's force-slip curve (which moves with mu, since the slip stiffness does not).
        threshold = p.abs_peak_fraction * peak_slip(friction, p.tyre)
        band = 0.5 * threshold
        brake_f = brake_f * _ramp_down(slip_f - threshold, band)
        brake_r = brake_r * _ramp_down(slip_r - threshold, band)
    return (drive_f, drive_r), (brake_f, brake_r)


def _body_rates(
    state: Any, forces_x: Pair, forces_y: Pair, p: VehicleConfig
) -> tuple[Any, Any, Any]:
    """CommonRoad STD's body dynamics: (d speed, d yaw rate, d side slip)."""
    steer, speed, beta = state[2], state[3], state[6]
    fx_f, fx_r = forces_x
    fy_f, fy_r = forces_y
    m, lf, lr = p.mass_kg, p.cg_to_front_axle_m, p.cg_to_rear_axle_m
    moving = speed > 0.5 * p.kinematic_blend_speed_mps
    safe_speed = ca.fmax(speed, 0.5 * p.kinematic_blend_speed_mps)
    speed_rate = (
        -fy_f * ca.sin(steer - beta)
        + fy_r * ca.sin(beta)
        + fx_r * ca.cos(beta)
        + fx_f * ca.cos(steer - beta)
    ) / m
    yaw_accel = (fy_f * ca.cos(steer) * lf - fy_r * lr + fx_f * ca.sin(steer) * lf) / (
        p.yaw_inertia_kgm2
    )
    beta_rate = ca.if_else(
        moving,
        -state[5]
        + (
            fy_f * ca.cos(steer - beta)
            + fy_r * ca.cos(beta)
            - fx_r * ca.sin(beta)
            + fx_f * ca.sin(steer - beta)
        )
        / (m * safe_speed),
        0.0,
    )
    return speed_rate, yaw_accel, beta_rate


def _wheel_rates(state: Any, forces_x: Pair, drives: Pair, brakes: Pair, p: VehicleConfig) -> Pair:
    """The wheels' angular accelerations; a locked wheel cannot turn backwards."""
    radius = p.wheel_radius_m
    rates = []
    for omega, force, brake, drive in zip(
        (state[7], state[8]), forces_x, brakes, drives, strict=True
    ):
        rate = (-radius * force + brake + drive) / p.wheel_inertia_kgm2
        rates.append(ca.if_else(omega <= 0.0, ca.fmax(rate, 0.0), rate))
    return rates[0], rates[1]


def _kinematic_rates(
    state: Any, steer_rate: Any, grounds: Pair, friction: Any, p: VehicleConfig
) -> tuple[Any, Any, Any, Pair, Any]:
    """The kinematic single-track model CommonRoad blends in near standstill:
    (d side slip, d yaw rate, yaw rate, wheel rates, d speed).

    Its acceleration is the lagged command held to the friction limit ``mu g``: the
    kinematic model has no tyres, and without that bound it would move a car from rest (or
    stop one) at any road friction, 4 m/s^2 on a road of mu = 1e-6.
    """
    steer, speed, beta = state[2], state[3], state[6]
    grip = friction * GRAVITY_MPS2
    accel = ca.fmin(ca.fmax(state[9], -grip), grip)
    lr, wheelbase, radius = p.cg_to_rear_axle_m, p.wheelbase_m, p.wheel_radius_m
    kin_beta_rate = (lr * steer_rate) / (
        wheelbase * ca.cos(steer) ** 2 * (1.0 + (ca.tan(steer) ** 2 * lr / wheelbase) ** 2)
    )
    kin_yaw_accel = (
        accel * ca.cos(beta) * ca.tan(steer)
        - speed * ca.sin(beta) * kin_beta_rate * ca.tan(steer)
        + speed * ca.cos(beta) * steer_rate / ca.cos(steer) ** 2
    ) / wheelbase
    kin_yaw_rate = speed * ca.cos(ca.atan(ca.tan(steer) * lr / wheelbase)) * ca.tan(steer)
    kin_yaw_rate = kin_yaw_rate / wheelbase
    kin_omega_rates = (
        (grounds[0] / radius - state[7]) / 0.02,
        (grounds[1] / radius - state[8]) / 0.02,
    )
    kin_accel = ca.if_else(ca.logic_and(speed <= 0.0, accel < 0.0), 0.0, accel)
    return kin_beta_rate, kin_yaw_accel, kin_yaw_rate, kin_omega_rates, kin_accel


def dynamics(state: Any, command: Any, friction: Any, p: VehicleConfig) -> Any:
    """Right-hand side dx/dt of the plant (CasADi), for state, command [delta, a] and mu.

    1. actuators; 2. slips and slip angles; 3. axle loads from the lagged acceleration;
    4. combined-slip tyre forces; 5. wheel torques; 6. body and wheel dynamics; 7. the
    kinematic model near standstill, blended in by speed.
    """
    speed, yaw, yaw_rate, beta, accel = state[3], state[4], state[5], state[6], state[9]
    # 1. Actuators: rate-limited first-order steering, first-order acceleration.
    steer_rate, accel_rate = _actuator_rates(state, command, p)
    # 2. Slip angles and longitudinal slips (denominators floored for low speeds).
    slips, alphas, grounds = _slips(state, p)
    # 3. Static load transfer from the lagged acceleration.
    loads = axle_loads_n(accel, p)
    # 4. Combined-slip tyre forces with the road friction as peak factor.
    forces_x, forces_y = _tyre_forces(slips, alphas, loads, friction, p)
    # 5. Wheel torques: drive (with traction control) or brake (with optional ABS).
    drives, brakes = _wheel_torques(accel, slips, loads[0], friction, p)
    # 6. Body and wheel dynamics (CommonRoad STD).
    speed_rate, yaw_accel, beta_rate = _body_rates(state, forces_x, forces_y, p)
    omega_f_rate, omega_r_rate = _wheel_rates(state, forces_x, drives, brakes, p)
    # 7. Kinematic single-track model for (near) standstill, blended in as CommonRoad does.
    kin_beta_rate, kin_yaw_accel, kin_yaw_rate, kin_omega, kin_accel = _kinematic_rates(
        state, steer_rate, grounds, friction, p
    )
    weight = 0.5 * (
        ca.tanh((speed - p.kinematic_blend_speed_mps) / p.kinematic_blend_width_mps) + 1.0
    )

    def blend(dynamic: Any, kinematic: Any) -> Any:
        return weight * dynamic + (1.0 - weight) * kinematic

    # No reversing: within an RK4 step the speed of an intermediate stage can dip below zero
    # when the car brakes at rest; it must not move the car backwards (it crept at mm/s).
    travel = ca.fmax(speed, 0.0)
    return ca.vertcat(
        travel * ca.cos(beta + yaw),
        travel * ca.sin(beta + yaw),
        steer_rate,
        blend(speed_rate, kin_accel),
        blend(yaw_rate, kin_yaw_rate),
        blend(yaw_accel, kin_yaw_accel),
        blend(beta_rate, kin_beta_rate),
        blend(omega_f_rate, kin_omega[0]),
        blend(omega_r_rate, kin_omega[1]),
        accel_rate,
    )
