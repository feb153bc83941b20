"""Pacejka magic-formula tyre forces with combined slip (CommonRoad's STD tyre model).

The formulas follow CommonRoad's ``tire_model`` (Althoff & Würsching, "CommonRoad: Vehicle
Models", 2020, with the ADAMS tyre coefficients). Each is written once over
:class:`~vlm_case.ops.MathOps`, so that the plant compiles them to one CasADi expression graph
(``ops=CASADI``) and the friction estimate evaluates the same formulas on NumPy arrays (the
default). Road friction scales the peak factors only (``D = mu F_z``); the slip stiffness
``K = p_k F_z`` is independent of mu, as on a real road where a slippery surface lowers the
force a tyre can reach, not its initial slope.
"""

from __future__ import annotations

import math
from typing import Any

from vlm_case.ops import NUMPY, MathOps
from vlm_case.vehicle.config import TyreConfig


def magic_core(b: Any, c: float, e: float, x: Any, ops: MathOps = NUMPY) -> Any:
    """The magic formula's shape inside the sine: ``C atan(B x - E (B x - atan(B x)))``."""
    bx = b * x
    return c * ops.atan(bx - e * (bx - ops.atan(bx)))


def normalised_force(
    slip: Any,
    mu: Any,
    stiffness: float,
    shape: float,
    curvature: float,
    offset_rad: float = 0.0,
    ops: MathOps = NUMPY,
) -> Any:
    """A pure-slip force per unit load, ``mu sin(C atan(B x - E (B x - atan(B x))) + offset)``
    with ``B = K / (C mu)``: :func:`longitudinal_force_pure` or :func:`lateral_force_pure`
    divided by the load (with the stiffness, shape and curvature of that direction)."""
    return mu * ops.sin(
        magic_core(stiffness / (shape * mu), shape, curvature, slip, ops) + offset_rad
    )


def longitudinal_force_pure(
    slip: Any, load_n: Any, peak: Any, p: TyreConfig, ops: MathOps = NUMPY
) -> Any:
    """Pure-slip longitudinal force F0_x (slip = 1 - R omega / u, positive when braking)."""
    kappa = -slip + p.p_hx1
    d = peak * load_n
    b = load_n * p.p_kx1 / (p.p_cx1 * d)
    # CommonRoad adds the vertical shift S_vx inside the sine, which its code does too.
    return d * ops.sin(magic_core(b, p.p_cx1, p.p_ex1, kappa, ops) + load_n * p.p_vx1)


def lateral_force_pure(
    slip_angle: Any, load_n: Any, peak: Any, p: TyreConfig, ops: MathOps = NUMPY
) -> Any:
    """Pure-slip lateral force F0_y (no camber, so the camber shifts vanish)."""
    d = peak * load_n
    b = load_n * p.p_ky1 / (p.p_cy1 * d)
    return d * ops.sin(magic_core(b, p.p_cy1, p.p_ey1, slip_angle, ops))


def longitudinal_force_combined(
    slip: Any, slip_angle: Any, pure_force: Any, p: TyreConfig, ops: MathOps = NUMPY
) -> Any:
    """Combined-slip longitudinal force: the pure force weighted by the slip angle."""
    b = p.r_bx1 / ops.sqrt(1.0 + (p.r_bx2 * slip) ** 2)  # r_bx1 cos(atan(r_bx2 slip))
    shift = p.r_hx1
    normaliser = ops.cos(magic_core(b, p.r_cx1, p.r_ex1, shift, ops))
    return (
        pure_force / normaliser * ops.cos(magic_core(b, p.r_cx1, p.r_ex1, slip_angle + shift, ops))
    )


def lateral_force_combined(
    slip: Any,
    slip_angle: Any,
    peak: Any,
    load_n: Any,
    pure_force: Any,
    p: TyreConfig,
    ops: MathOps = NUMPY,
) -> Any:
    """Combined-slip lateral force: the pure force weighted by the longitudinal slip."""
    b = p.r_by1 / ops.sqrt(1.0 + (p.r_by2 * (slip_angle - p.r_by3)) ** 2)  # r_by1 cos(atan(.))
    shift = p.r_hy1
    normaliser = ops.cos(magic_core(b, p.r_cy1, p.r_ey1, shift, ops))
    weight = ops.cos(magic_core(b, p.r_cy1, p.r_ey1, slip + shift, ops))
    induced = peak * load_n * p.r_vy1 / ops.sqrt(1.0 + (p.r_vy4 * slip_angle) ** 2)
    return pure_force / normaliser * weight + induced * ops.sin(p.r_vy5 * ops.atan(p.r_vy6 * slip))


def peak_slip(friction: Any, tyre: TyreConfig) -> Any:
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
