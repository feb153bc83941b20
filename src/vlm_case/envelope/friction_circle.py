"""U_fric: the shared friction budget that couples braking and steering (paper Eqs. 8-9).

With the friction-utilisation margin f_m (docs/design.md, "Friction margin") the circle reads
``a^2 + a_y^2 <= (f_m mu g)^2`` with ``a_y = v^2 tan(delta) / L``; f_m = 1 is the paper's pure
circle. Tyres saturate a few percent below mu g (load transfer, combined slip, actuator lag),
which is why the default keeps 15 % in reserve.
"""

from __future__ import annotations

from typing import Any

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.ops import NUMPY, MathOps


def friction_limit_mps2(friction_coeff: Any, config: EnvelopeConfig) -> Any:
    """Radius of the friction circle, f_m mu g, in m/s^2."""
    return config.friction_margin * friction_coeff * config.gravity_mps2


def lateral_accel_mps2(
    speed_mps: Any, steer_rad: Any, config: EnvelopeConfig, ops: MathOps = NUMPY
) -> Any:
    """Kinematic lateral (centripetal) acceleration a_y = v^2 tan(delta) / L, in m/s^2."""
    return speed_mps**2 * ops.tan(steer_rad) / config.wheelbase_m


def total_accel_mps2(accel_mps2: Any, lat_accel_mps2: Any, ops: MathOps = NUMPY) -> Any:
    """Magnitude of the combined acceleration demand sqrt(a^2 + a_y^2), in m/s^2."""
    return ops.sqrt(accel_mps2**2 + lat_accel_mps2**2)


def friction_margin_mps2(
    accel_mps2: Any,
    lat_accel_mps2: Any,
    friction_coeff: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """Signed margin of U_fric, f_m mu g - sqrt(a^2 + a_y^2), in m/s^2 (>= 0 inside)."""
    return friction_limit_mps2(friction_coeff, config) - total_accel_mps2(
        accel_mps2, lat_accel_mps2, ops
    )


def friction_usage(
    accel_mps2: Any,
    lat_accel_mps2: Any,
    friction_coeff: Any,
    config: EnvelopeConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """Share of the friction budget used, sqrt(a^2 + a_y^2) / (f_m mu g) (dimensionless)."""
    return total_accel_mps2(accel_mps2, lat_accel_mps2, ops) / friction_limit_mps2(
        friction_coeff, config
    )
