"""Pacejka magic-formula tyre forces with combined slip (CommonRoad's STD tyre model).

The formulas follow CommonRoad's ``tire_model`` (Althoff & Würsching, "CommonRoad: Vehicle
Models", 2020, with the ADAMS tyre coefficients), written with CasADi operations so that the
plant compiles to one expression graph. Road friction scales the peak factors only
(``D = mu F_z``); the slip stiffness ``K = p_k F_z`` is independent of mu, as on a real road
where a slippery surface lowers the force a tyre can reach, not its initial slope.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from vlm_case.sim.vehicle_params import TyreParameters


def _magic(b: Any, c: float, e: float, x: Any) -> Any:
    """The magic-formula shape sin-free core: C atan(B x - E (B x - atan(B x)))."""
    bx = b * x
    return c * ca.atan(bx - e * (bx - ca.atan(bx)))


def longitudinal_force_pure(slip: Any, load_n: Any, peak: Any, p: TyreParameters) -> Any:
    """Pure-slip longitudinal force F0_x (slip = 1 - R omega / u, positive when braking)."""
    kappa = -slip + p.p_hx1
    d = peak * load_n
    b = load_n * p.p_kx1 / (p.p_cx1 * d)
    # CommonRoad adds the vertical shift S_vx inside the sine, which its code does too.
    return d * ca.sin(_magic(b, p.p_cx1, p.p_ex1, kappa) + load_n * p.p_vx1)


def lateral_force_pure(slip_angle: Any, load_n: Any, peak: Any, p: TyreParameters) -> Any:
    """Pure-slip lateral force F0_y (no camber, so the camber shifts vanish)."""
    d = peak * load_n
    b = load_n * p.p_ky1 / (p.p_cy1 * d)
    return d * ca.sin(_magic(b, p.p_cy1, p.p_ey1, slip_angle))


def longitudinal_force_combined(
    slip: Any, slip_angle: Any, pure_force: Any, p: TyreParameters
) -> Any:
    """Combined-slip longitudinal force: the pure force weighted by the slip angle."""
    b = p.r_bx1 / ca.sqrt(1.0 + (p.r_bx2 * slip) ** 2)  # r_bx1 cos(atan(r_bx2 slip))
    shift = p.r_hx1
    normaliser = ca.cos(_magic(b, p.r_cx1, p.r_ex1, shift))
    return pure_force / normaliser * ca.cos(_magic(b, p.r_cx1, p.r_ex1, slip_angle + shift))


def lateral_force_combined(
    slip: Any, slip_angle: Any, peak: Any, load_n: Any, pure_force: Any, p: TyreParameters
) -> Any:
    """Combined-slip lateral force: the pure force weighted by the longitudinal slip."""
    b = p.r_by1 / ca.sqrt(1.0 + (p.r_by2 * (slip_angle - p.r_by3)) ** 2)  # r_by1 cos(atan(.))
    shift = p.r_hy1
    normaliser = ca.cos(_magic(b, p.r_cy1, p.r_ey1, shift))
    weight = ca.cos(_magic(b, p.r_cy1, p.r_ey1, slip + shift))
    induced = peak * load_n * p.r_vy1 / ca.sqrt(1.0 + (p.r_vy4 * slip_angle) ** 2)
    return pure_force / normaliser * weight + induced * ca.sin(p.r_vy5 * ca.atan(p.r_vy6 * slip))
