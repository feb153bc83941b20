"""The ego plant: a dynamic single-track model with combined-slip tyres and road friction.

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

Below 0.2 m/s the model blends into the kinematic single-track model as CommonRoad does. The
plant is integrated with fixed 1 ms steps of RK4 (<= 2 ms), each split into 4 (or 16)
sub-steps where the stiff wheel-speed mode needs it (below about 8 m/s; see
:func:`_plant_substep`); a CasADi function advances a whole control period in one call,
which is what makes it fast.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from vlm_case.sim.friction import GRAVITY_MPS2
from vlm_case.sim.tyres import (
    lateral_force_combined,
    lateral_force_pure,
    longitudinal_force_combined,
    longitudinal_force_pure,
)
from vlm_case.sim.vehicle_params import TyreParameters, VehicleParameters
from vlm_case.validation import ConfigError, require_in_range

FloatArray = NDArray[np.float64]

STATE_NAMES = (
    "x_m",
    "y_m",
    "steer_rad",
    "speed_mps",
    "yaw_rad",
    "yaw_rate_radps",
    "slip_angle_rad",
    "front_wheel_speed_radps",
    "rear_wheel_speed_radps",
    "accel_actual_mps2",
)
"""Plant state, in order: CommonRoad's nine STD states, then the lagged acceleration."""


TOP_SPEED_BAND_MPS = 2.0
"""The drive force fades to zero over this speed band below the vehicle's top speed."""


def peak_slip(friction: Any, tyre: TyreParameters) -> Any:
    """Longitudinal slip at which the pure-slip force peaks, for road friction ``friction``.

    The peak is where C atan(B k - E (B k - atan(B k))) = pi / 2. With B = K / (C D),
    K = p_kx1 F_z and D = mu F_z, the load cancels: k_peak = x* C mu / p_kx1, where x*
    solves x - E (x - atan x) = tan(pi / (2 C)).
    """
    target = math.tan(math.pi / (2.0 * tyre.p_cx1))
    low, high = 0.0, 100.0
    for _ in range(80):  # bisection: the left side increases monotonically in x
        middle = 0.5 * (low + high)
        value = middle - tyre.p_ex1 * (middle - math.atan(middle))
        low, high = (middle, high) if value < target else (low, middle)
    return 0.5 * (low + high) * tyre.p_cx1 * friction / tyre.p_kx1


def _ramp_down(excess: Any, band: Any) -> Any:
    """1 below zero excess, 0 beyond ``band``, linear between (a slip controller's gain)."""
    return ca.fmin(ca.fmax(1.0 - excess / band, 0.0), 1.0)


def dynamics(state: Any, command: Any, friction: Any, p: VehicleParameters) -> Any:
    """Right-hand side dx/dt of the plant (CasADi), for state, command [delta, a] and mu."""
    _, _, steer, speed, yaw, yaw_rate, beta, omega_f, omega_r, accel = (
        state[i] for i in range(len(STATE_NAMES))
    )
    steer_cmd, accel_cmd = command[0], command[1]
    lf, lr, wheelbase = p.cg_to_front_axle_m, p.cg_to_rear_axle_m, p.wheelbase_m
    m, radius = p.mass_kg, p.wheel_radius_m
    # 1. Actuators: rate-limited first-order steering, first-order acceleration.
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
    accel_rate = (accel_target - accel) / p.accel_time_constant_s
    # 2. Slip angles and longitudinal slips (denominators floored for low speeds).
    moving = speed > 0.5 * p.kinematic_blend_speed_mps
    safe_speed = ca.fmax(speed, 0.5 * p.kinematic_blend_speed_mps)
    lateral = speed * ca.sin(beta)
    forward = safe_speed * ca.cos(beta)
    alpha_f = ca.if_else(moving, ca.atan((lateral + yaw_rate * lf) / forward) - steer, 0.0)
    alpha_r = ca.if_else(moving, ca.atan((lateral - yaw_rate * lr) / forward), 0.0)
    wheel_speed_f = ca.fmax(
        0.0, speed * ca.cos(beta) * ca.cos(steer) + (lateral + lf * yaw_rate) * ca.sin(steer)
    )
    wheel_speed_r = ca.fmax(0.0, speed * ca.cos(beta))
    # Slip (v - r omega) / v with only the denominator floored: a freely rolling wheel has no
    # slip at any speed (flooring v in the numerator too would make it spin up to the floor).
    slip_f = (wheel_speed_f - radius * omega_f) / ca.fmax(wheel_speed_f, p.slip_speed_floor_mps)
    slip_r = (wheel_speed_r - radius * omega_r) / ca.fmax(wheel_speed_r, p.slip_speed_floor_mps)
    # 3. Static load transfer from the lagged acceleration.
    load_f = m * (-accel * p.cg_height_m + GRAVITY_MPS2 * lr) / wheelbase
    load_r = m * (accel * p.cg_height_m + GRAVITY_MPS2 * lf) / wheelbase
    # 4. Combined-slip tyre forces with the road friction as peak factor.
    tyre = p.tyre
    fx0_f = longitudinal_force_pure(slip_f, load_f, friction, tyre)
    fx0_r = longitudinal_force_pure(slip_r, load_r, friction, tyre)
    fy0_f = lateral_force_pure(alpha_f, load_f, friction, tyre)
    fy0_r = lateral_force_pure(alpha_r, load_r, friction, tyre)
    fx_f = longitudinal_force_combined(slip_f, alpha_f, fx0_f, tyre)
    fx_r = longitudinal_force_combined(slip_r, alpha_r, fx0_r, tyre)
    fy_f = lateral_force_combined(slip_f, alpha_f, friction, load_f, fy0_f, tyre)
    fy_r = lateral_force_combined(slip_r, alpha_r, friction, load_r, fy0_r, tyre)
    # 5. Wheel torques: drive (with traction control) or brake (with optional ABS).
    total_torque = m * radius * accel
    drive = ca.fmax(total_torque, 0.0)
    brake = ca.fmin(total_torque, 0.0)
    drive_f, drive_r = p.drive_front_share * drive, (1.0 - p.drive_front_share) * drive
    # Brake split: fixed, or (default) in proportion to the axle loads, as electronic
    # brake-force distribution does (about 70/30 at -8 m/s^2 on dry, 59/41 at -2 on snow).
    front_share = (
        p.brake_front_share if p.brake_front_share is not None else load_f / (m * GRAVITY_MPS2)
    )
    brake_f, brake_r = front_share * brake, (1.0 - front_share) * brake
    if p.traction_control:
        drive_f = drive_f * _ramp_down(-slip_f - p.traction_slip_threshold, p.slip_control_band)
        drive_r = drive_r * _ramp_down(-slip_r - p.traction_slip_threshold, p.slip_control_band)
    if p.abs_enabled:
        # An idealised ABS: brake torque is released as the slip passes the peak of the
        # road's force-slip curve (which moves with mu, since the slip stiffness does not).
        threshold = p.abs_peak_fraction * peak_slip(friction, tyre)
        band = 0.5 * threshold
        brake_f = brake_f * _ramp_down(slip_f - threshold, band)
        brake_r = brake_r * _ramp_down(slip_r - threshold, band)
    # 6. Body and wheel dynamics (CommonRoad STD); a locked wheel cannot turn backwards.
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
        -yaw_rate
        + (
            fy_f * ca.cos(steer - beta)
            + fy_r * ca.cos(beta)
            - fx_r * ca.sin(beta)
            + fx_f * ca.sin(steer - beta)
        )
        / (m * safe_speed),
        0.0,
    )
    omega_f_rate = (-radius * fx_f + brake_f + drive_f) / p.wheel_inertia_kgm2
    omega_r_rate = (-radius * fx_r + brake_r + drive_r) / p.wheel_inertia_kgm2
    omega_f_rate = ca.if_else(omega_f <= 0.0, ca.fmax(omega_f_rate, 0.0), omega_f_rate)
    omega_r_rate = ca.if_else(omega_r <= 0.0, ca.fmax(omega_r_rate, 0.0), omega_r_rate)
    # 7. Kinematic single-track model for (near) standstill, blended in as CommonRoad does.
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
    kin_omega_f_rate = (wheel_speed_f / radius - omega_f) / 0.02
    kin_omega_r_rate = (wheel_speed_r / radius - omega_r) / 0.02
    weight = 0.5 * (
        ca.tanh((speed - p.kinematic_blend_speed_mps) / p.kinematic_blend_width_mps) + 1.0
    )
    kin_accel = ca.if_else(ca.logic_and(speed <= 0.0, accel < 0.0), 0.0, accel)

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
        blend(omega_f_rate, kin_omega_f_rate),
        blend(omega_r_rate, kin_omega_r_rate),
        accel_rate,
    )


def _clamp_state(state: Any) -> Any:
    """No reversing: speed and wheel speeds stay >= 0 after each integration step."""
    parts = [state[i] for i in range(len(STATE_NAMES))]
    for index in (3, 7, 8):
        parts[index] = ca.fmax(parts[index], 0.0)
    return ca.vertcat(*parts)


WHEEL_STATES = (
    STATE_NAMES.index("front_wheel_speed_radps"),
    STATE_NAMES.index("rear_wheel_speed_radps"),
)

RK4_STIFFNESS_LIMIT = 2.0
"""Largest |lambda| dt a step may take on the stiff wheel mode (RK4 is stable to 2.785)."""

SUBSTEP_CHOICES = (1, 4, 16)
"""How many equal sub-steps a plant step may be split into where the wheel mode is stiff."""


def wheel_stiffness_per_s(state: Any, command: Any, friction: Any, p: VehicleParameters) -> Any:
    """The faster wheel-speed mode's rate, max over the axles of -d(omega_rate)/d(omega).

    About r^2 K_x / (I_w v) with the slip stiffness K_x and the slip speed v floored at
    3 m/s: 5,400 1/s at or below 3 m/s (a time constant of 0.18 ms front, 0.22 ms rear),
    1,600 1/s at 10 m/s.
    """
    rates = dynamics(state, command, friction, p)
    return ca.fmax(*[-ca.jacobian(rates[i], state[i]) for i in WHEEL_STATES])


def _rk4(p: VehicleParameters, dt_s: float, count: int) -> ca.Function:
    """``count`` RK4 steps of ``dt_s`` as one function (state, command, friction) -> state."""
    state = ca.SX.sym("state", len(STATE_NAMES))
    command = ca.SX.sym("command", 2)
    friction = ca.SX.sym("friction")
    rhs = ca.Function("rhs", [state, command, friction], [dynamics(state, command, friction, p)])
    k1 = rhs(state, command, friction)
    k2 = rhs(state + 0.5 * dt_s * k1, command, friction)
    k3 = rhs(state + 0.5 * dt_s * k2, command, friction)
    k4 = rhs(state + dt_s * k3, command, friction)
    next_state = _clamp_state(state + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    one = ca.Function(f"rk4_{count}", [state, command, friction], [next_state])
    if count == 1:
        return one
    x, u, mu = ca.MX.sym("x", len(STATE_NAMES)), ca.MX.sym("u", 2), ca.MX.sym("mu")
    repeated = one.fold(count)(x, ca.repmat(u, 1, count), ca.repmat(mu, 1, count))
    return ca.Function(f"rk4_x{count}", [x, u, mu], [repeated])


def _plant_substep(p: VehicleParameters, dt_s: float, adaptive: bool) -> ca.Function:
    """One plant step of ``dt_s``: RK4, split into sub-steps where the wheel mode is stiff.

    The wheel-speed mode is far faster than the body (see :func:`wheel_stiffness_per_s`):
    one 1 ms RK4 step is linearly unstable on it below about 6 m/s (|lambda| dt 5.4 at the
    3 m/s slip floor) and gets the low-speed slip wrong. Each step therefore measures the
    mode's stiffness at its start and takes 1, 4 or 16 equal RK4 sub-steps, the fewest that
    keep |lambda| dt within :data:`RK4_STIFFNESS_LIMIT`: above about 8 m/s one step, below
    it four (0.25 ms). Only the chosen branch is evaluated.
    """
    if not adaptive:
        return _rk4(p, dt_s, 1)
    choices = [_rk4(p, dt_s / count, count) for count in SUBSTEP_CHOICES]
    state = ca.SX.sym("state", len(STATE_NAMES))
    command = ca.SX.sym("command", 2)
    friction = ca.SX.sym("friction")
    stiffness = wheel_stiffness_per_s(state, command, friction, p) * dt_s
    index = sum(
        (stiffness > RK4_STIFFNESS_LIMIT * count for count in SUBSTEP_CHOICES[:-1]), ca.SX(0)
    )
    choose = ca.Function("substeps", [state, command, friction], [index])
    switch = ca.Function.conditional("wheel_substeps", choices[:-1], choices[-1])
    x, u, mu = ca.MX.sym("x", len(STATE_NAMES)), ca.MX.sym("u", 2), ca.MX.sym("mu")
    return ca.Function("plant_substep", [x, u, mu], [switch(choose(x, u, mu), x, u, mu)])


def build_stepper(
    p: VehicleParameters, dt_s: float, substeps: int, *, adaptive: bool = True
) -> ca.Function:
    """A CasADi function advancing the plant by ``substeps`` steps of ``dt_s``.

    Inputs (state[10], command[2], friction); output the next state. Command and friction
    are held over the whole call (one control period).

    Args:
        p: the vehicle.
        dt_s: the plant step (<= 2 ms).
        substeps: plant steps per call.
        adaptive: split a step where the wheel mode is stiff (see :func:`_plant_substep`);
            False takes plain RK4 steps, stable only for steps well below 0.5 ms (what the
            tests use as a fine-step reference).
    """
    require_in_range("dt_s", dt_s, 0.0, 0.002, low_inclusive=False)
    if substeps < 1:
        raise ConfigError("substeps: must be >= 1")
    one_step = _plant_substep(p, dt_s, adaptive)
    x0 = ca.MX.sym("x0", len(STATE_NAMES))
    u0 = ca.MX.sym("u0", 2)
    mu0 = ca.MX.sym("mu0")
    if substeps > 1:
        result = one_step.fold(substeps)(
            x0, ca.repmat(u0, 1, substeps), ca.repmat(mu0, 1, substeps)
        )
    else:
        result = one_step(x0, u0, mu0)
    return ca.Function(
        "plant_step", [x0, u0, mu0], [result], ["state", "command", "friction"], ["next_state"]
    )


def initial_state(
    p: VehicleParameters, *, x_m: float, y_m: float, yaw_rad: float, speed_mps: float = 0.0
) -> FloatArray:
    """A straight-ahead state with rolling wheels at ``speed_mps``."""
    state = np.zeros(len(STATE_NAMES))
    state[0], state[1], state[3], state[4] = x_m, y_m, speed_mps, yaw_rad
    state[7] = state[8] = speed_mps / p.wheel_radius_m
    return state


@dataclass(frozen=True, slots=True)
class PlantState:
    """A readable view of one plant state vector."""

    x_m: float
    y_m: float
    steer_rad: float
    speed_mps: float
    yaw_rad: float
    yaw_rate_radps: float
    slip_angle_rad: float
    front_wheel_speed_radps: float
    rear_wheel_speed_radps: float
    accel_actual_mps2: float

    @classmethod
    def from_vector(cls, vector: FloatArray) -> PlantState:
        """Name the entries of a state vector."""
        return cls(*(float(value) for value in vector))

    def to_vector(self) -> FloatArray:
        """The state vector, in :data:`STATE_NAMES` order."""
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)])
