"""Pacejka magic-formula tyre forces with combined slip (CommonRoad's STD tyre model).

The formulas follow CommonRoad's ``tire_model`` (Althoff & Würsching, "CommonRoad: Vehicle
Models", 2020, with the ADAMS tyre coefficients), written with CasADi operations so that the
plant compiles to one expression graph. Road friction scales the peak factors only
(``D = mu F_z``); the slip stiffness ``K = p_k F_z`` is independent of mu, as on a real road
where a slippery surface lowers the force a tyre can reach, not its initial slope.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca


@dataclass(frozen=True, slots=True)
class TyreParameters:
    """Magic-formula coefficients (CommonRoad's ADAMS set; peak factors set by mu at run time)."""

    p_cx1: float = 1.6411
    p_ex1: float = 0.46403
    p_kx1: float = 22.303
    p_hx1: float = 0.0012297
    p_vx1: float = -8.8098e-06
    r_bx1: float = 13.276
    r_bx2: float = -13.778
    r_cx1: float = 1.2568
    r_ex1: float = 0.65225
    r_hx1: float = 0.0050722
    p_cy1: float = 1.3507
    p_ey1: float = -0.0074722
    p_ky1: float = -21.92
    r_by1: float = 7.1433
    r_by2: float = 9.1916
    r_by3: float = -0.027856
    r_cy1: float = 1.0719
    r_ey1: float = -0.27572
    r_hy1: float = 5.7448e-06
    r_vy1: float = -0.027825
    r_vy4: float = 12.12
    r_vy5: float = 1.9
    r_vy6: float = -10.704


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
