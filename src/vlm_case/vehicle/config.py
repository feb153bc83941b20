"""The ``vehicle`` section of the configuration tree: the ego car and its tyres.

The one definition of the vehicle: the plant integrates it, the friction estimate inverts its
tyre, and the root tree derives the envelope's and the controllers' geometry and lags from it.
Reading it needs no CasADi.
"""

from __future__ import annotations

from dataclasses import field

from vlm_case.validation import (
    finite,
    flag,
    non_negative,
    positive,
    require_in_range,
    settings,
    within,
)


@settings
class TyreConfig:
    """Magic-formula coefficients (CommonRoad's ADAMS set; peak factors set by mu at run time)."""

    p_cx1: float = finite(1.6411)
    p_ex1: float = finite(0.46403)
    p_kx1: float = finite(22.303)
    p_hx1: float = finite(0.0012297)
    p_vx1: float = finite(-8.8098e-06)
    r_bx1: float = finite(13.276)
    r_bx2: float = finite(-13.778)
    r_cx1: float = finite(1.2568)
    r_ex1: float = finite(0.65225)
    r_hx1: float = finite(0.0050722)
    p_cy1: float = finite(1.3507)
    p_ey1: float = finite(-0.0074722)
    p_ky1: float = finite(-21.92)
    r_by1: float = finite(7.1433)
    r_by2: float = finite(9.1916)
    r_by3: float = finite(-0.027856)
    r_cy1: float = finite(1.0719)
    r_ey1: float = finite(-0.27572)
    r_hy1: float = finite(5.7448e-06)
    r_vy1: float = finite(-0.027825)
    r_vy4: float = finite(12.12)
    r_vy5: float = finite(1.9)
    r_vy6: float = finite(-10.704)


@settings
class VehicleConfig:
    """A mid-size sedan close to the paper's: the one definition of the ego vehicle.

    Where the values come from: the geometry (wheelbase 2.875 m, 4.7 x 1.9 m) is the
    paper's, which is that of a Tesla Model 3 (CARLA's ``vehicle.tesla.model3``). Mass
    1500 kg, yaw inertia 2600 kg m^2, the axle positions (l_f 1.30 m, l_r 1.575 m) and the
    centre-of-mass height 0.55 m are round values for a car of that class from the project's
    prototype study, not measurements of one car. Wheel radius and inertia are typical of
    a 17-inch wheel. The tyre coefficients are CommonRoad's ADAMS set, with both peak
    factors set to the road's mu.

    Limits: ``accel_max_mps2`` is a flat drive limit of 4 m/s^2 at every speed below the top
    speed (where the drive fades out over its last 2 m/s). CommonRoad's STD instead limits
    the acceleration by power above a switching speed (a_max v_switch / v); at 25 m/s a
    flat 4 m/s^2 is what 150 kW gives this car, and no controller here asks for more than
    3 m/s^2, so the choice only matters for a user's own controller at high speed.
    ``brake_front_share = None`` splits braking by axle load (electronic brake-force
    distribution); a number fixes the front share. The envelope's wheelbase, length and
    width and the controllers' actuator lag are derived from these values in the
    configuration tree.
    """

    mass_kg: float = positive(1500.0)
    yaw_inertia_kgm2: float = positive(2600.0)
    cg_to_front_axle_m: float = positive(1.30)
    cg_to_rear_axle_m: float = positive(1.575)
    cg_height_m: float = non_negative(0.55)
    length_m: float = positive(4.7)
    width_m: float = positive(1.9)
    wheel_radius_m: float = positive(0.33)
    wheel_inertia_kgm2: float = positive(1.2)
    drive_front_share: float = within(0.55, 0.0, 1.0)
    brake_front_share: float | None = None
    accel_time_constant_s: float = positive(0.2)
    steer_time_constant_s: float = positive(0.05)
    steer_rate_max_radps: float = positive(0.7)
    steer_max_rad: float = positive(0.5)
    accel_max_mps2: float = positive(4.0)
    brake_max_mps2: float = positive(10.0)
    top_speed_mps: float = positive(60.0)
    traction_control: bool = flag(True)
    abs_enabled: bool = flag(False)
    traction_slip_threshold: float = finite(0.08)
    abs_peak_fraction: float = positive(1.0)
    slip_control_band: float = positive(0.05)
    slip_speed_floor_mps: float = positive(3.0)
    kinematic_blend_speed_mps: float = positive(0.2)
    kinematic_blend_width_mps: float = positive(0.05)
    tyre: TyreConfig = field(default_factory=TyreConfig)

    def __post_init__(self) -> None:
        if self.brake_front_share is not None:
            require_in_range("brake_front_share", self.brake_front_share, 0.0, 1.0)

    @property
    def wheelbase_m(self) -> float:
        """L = l_f + l_r."""
        return self.cg_to_front_axle_m + self.cg_to_rear_axle_m
