"""What a car's own sensors say about its tyres: one step's slips, slip angles and forces.

The sensors are the wheel speeds, the ground speed, the yaw rate, the side-slip angle (what an
ESC side-slip observer estimates; here the plant's with noise) and the IMU's accelerations.
The slips, slip angles and axle loads come from them by the plant's own formulas
(:mod:`vlm_case.vehicle.axles`); each axle's longitudinal force per unit load comes from the
IMU's a_x with the load transfer and the drive's or the brakes' split between the axles, the
lateral one is ``|a_y| / g`` (a steady turn loads both axles alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.ops import FLOATS
from vlm_case.vehicle.axles import (
    axle_loads_n,
    brake_front_share,
    longitudinal_slip,
    slip_angles_rad,
    wheel_ground_speeds_mps,
)
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.state import PlantState


@dataclass(frozen=True, slots=True)
class TyreReading:
    """One control step's sensor reading of the tyres, per axle (front, rear).

    Attributes:
        slips: the magic formula's longitudinal input ``p_hx1 - slip`` (positive driving).
        slip_angles_rad: slip angles.
        forces_x: longitudinal force / load (positive driving), from the IMU's a_x, the load
            transfer and how the drive or the brakes split the force between the axles.
        loads_n: the axle loads (the formula's vertical shift scales with them).
        force_y: |a_y| / g from the IMU (each axle's share in a steady turn).
        slip_std, slip_angle_std_rad: the standard deviations the sensor noise gives the
            slips and the slip angles.
    """

    slips: tuple[float, float]
    slip_angles_rad: tuple[float, float]
    forces_x: tuple[float, float]
    force_y: float
    loads_n: tuple[float, float]
    slip_std: float
    slip_angle_std_rad: float


def read_sensors(
    state: PlantState,
    previous_speed_mps: float,
    period_s: float,
    vehicle: VehicleConfig,
    config: FrictionEstimateConfig,
    rng: np.random.Generator,
) -> TyreReading:
    """What a car's sensors say about its tyres this step (with the configured noise)."""
    # 1. The sensors: ground speed, side slip (an ESC observer's), yaw rate, wheel speeds.
    speed = state.speed_mps + rng.normal(0.0, config.speed_noise_mps)
    beta = state.slip_angle_rad + rng.normal(0.0, config.side_slip_noise_rad)
    yaw_rate = state.yaw_rate_radps + rng.normal(0.0, config.yaw_rate_noise_radps)
    omega_f = state.front_wheel_speed_radps + rng.normal(0.0, config.wheel_speed_noise_radps)
    omega_r = state.rear_wheel_speed_radps + rng.normal(0.0, config.wheel_speed_noise_radps)
    lf, lr = vehicle.cg_to_front_axle_m, vehicle.cg_to_rear_axle_m
    radius, steer, floor = vehicle.wheel_radius_m, state.steer_rad, config.min_speed_mps
    # 2. Slips and slip angles, by the plant's own formulas.
    forward = max(speed * math.cos(beta), floor)
    lateral = speed * math.sin(beta)
    alpha_f, alpha_r = slip_angles_rad(lateral, yaw_rate, forward, steer, vehicle, FLOATS)
    wheel_f, wheel_r = wheel_ground_speeds_mps(speed, beta, yaw_rate, steer, vehicle, FLOATS)
    slip_f = longitudinal_slip(wheel_f, omega_f, vehicle, floor, FLOATS)
    slip_r = longitudinal_slip(wheel_r, omega_r, vehicle, floor, FLOATS)
    # 3. The IMU's accelerations.
    accel_x = (state.speed_mps - previous_speed_mps) / period_s
    accel_x += rng.normal(0.0, config.imu_noise_mps2)
    accel_y = state.speed_mps * state.yaw_rate_radps + rng.normal(0.0, config.imu_noise_mps2)
    # 4. Axle loads with the load transfer; each axle's share of the longitudinal force.
    load_f, load_r = axle_loads_n(accel_x, vehicle)
    share_f = vehicle.drive_front_share if accel_x >= 0.0 else brake_front_share(load_f, vehicle)
    force = vehicle.mass_kg * accel_x
    load_f, load_r = max(load_f, 1.0), max(load_r, 1.0)
    shift = vehicle.tyre.p_hx1
    return TyreReading(
        slips=(shift - slip_f, shift - slip_r),
        slip_angles_rad=(alpha_f, alpha_r),
        forces_x=(share_f * force / load_f, (1.0 - share_f) * force / load_r),
        force_y=abs(accel_y) / GRAVITY_MPS2,
        loads_n=(load_f, load_r),
        slip_std=math.hypot(radius * config.wheel_speed_noise_radps, config.speed_noise_mps)
        / forward,
        slip_angle_std_rad=math.hypot(
            config.side_slip_noise_rad, max(lf, lr) * config.yaw_rate_noise_radps / forward
        ),
    )
