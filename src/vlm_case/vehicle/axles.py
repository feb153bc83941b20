"""What each axle sees: its ground speed, slip, slip angle, load and share of the braking.

Written once over :class:`~vlm_case.ops.MathOps`: the plant builds its CasADi equations from
these, and the friction estimate applies them to the car's noisy sensor readings.
"""

from __future__ import annotations

from typing import Any

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.ops import NUMPY, MathOps
from vlm_case.vehicle.config import VehicleConfig


def wheel_ground_speeds_mps(
    speed_mps: Any,
    slip_angle_rad: Any,
    yaw_rate_radps: Any,
    steer_rad: Any,
    vehicle: VehicleConfig,
    ops: MathOps = NUMPY,
) -> tuple[Any, Any]:
    """The ground speed along each wheel's heading (front, rear) of a car with body side slip
    ``slip_angle_rad``: what the wheel's circumferential speed is compared with."""
    lateral = speed_mps * ops.sin(slip_angle_rad)
    front = speed_mps * ops.cos(slip_angle_rad) * ops.cos(steer_rad) + (
        lateral + vehicle.cg_to_front_axle_m * yaw_rate_radps
    ) * ops.sin(steer_rad)
    rear = speed_mps * ops.cos(slip_angle_rad)
    return front, rear


def longitudinal_slip(
    ground_speed_mps: Any,
    wheel_speed_radps: Any,
    vehicle: VehicleConfig,
    floor_mps: float,
    ops: MathOps = NUMPY,
) -> Any:
    """Slip (v - r omega) / max(v, floor), positive when braking.

    Only the denominator is floored: a freely rolling wheel has no slip at any speed (flooring
    v in the numerator too would make it spin up to the floor).
    """
    radius = vehicle.wheel_radius_m
    return (ground_speed_mps - radius * wheel_speed_radps) / ops.fmax(ground_speed_mps, floor_mps)


def slip_angles_rad(
    lateral_mps: Any,
    yaw_rate_radps: Any,
    forward_mps: Any,
    steer_rad: Any,
    vehicle: VehicleConfig,
    ops: MathOps = NUMPY,
) -> tuple[Any, Any]:
    """The front and rear slip angles of a single-track car whose centre of mass moves at
    ``forward_mps`` along and ``lateral_mps`` across its heading."""
    front = ops.atan((lateral_mps + yaw_rate_radps * vehicle.cg_to_front_axle_m) / forward_mps)
    rear = ops.atan((lateral_mps - yaw_rate_radps * vehicle.cg_to_rear_axle_m) / forward_mps)
    return front - steer_rad, rear


def axle_loads_n(accel_mps2: Any, vehicle: VehicleConfig) -> tuple[Any, Any]:
    """Static axle loads (front, rear) with the load transfer of acceleration ``accel_mps2``."""
    mass, height, wheelbase = vehicle.mass_kg, vehicle.cg_height_m, vehicle.wheelbase_m
    front = mass * (-accel_mps2 * height + GRAVITY_MPS2 * vehicle.cg_to_rear_axle_m) / wheelbase
    rear = mass * (accel_mps2 * height + GRAVITY_MPS2 * vehicle.cg_to_front_axle_m) / wheelbase
    return front, rear


def brake_front_share(front_load_n: Any, vehicle: VehicleConfig) -> Any:
    """The front axle's share of the braking: fixed, or (``brake_front_share`` None, the
    default) in proportion to the axle loads, as electronic brake-force distribution does
    (about 70/30 at -8 m/s^2 on dry, 59/41 at -2 on snow)."""
    if vehicle.brake_front_share is not None:
        return vehicle.brake_front_share
    return front_load_n / (vehicle.mass_kg * GRAVITY_MPS2)
