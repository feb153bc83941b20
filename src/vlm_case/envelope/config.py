"""The ``envelope`` section of the configuration tree: the physical and RSS parameters of
U_safe, with their defaults (see docs/design.md, "The longitudinal distance" and on)."""

from __future__ import annotations

import dataclasses
from dataclasses import field

from vlm_case.constants import GRAVITY_MPS2
from vlm_case.validation import ConfigError, flag, non_negative, positive, settings, within


@settings
class SmoothingConfig:
    """Widths of the smooth approximations of max, min and |.| (0 = exact, the default).

    A gradient-based solver (the MPC) wants smooth expressions; a monitor wants exact ones.
    Every smoothing used here errs on the safe side except the square-root floors, which
    move by less than the width: smooth max(x, 0) >= max(x, 0) (larger drift), smooth |x| >= |x|
    (larger footprint), smooth min(b, b_max) <= min (less assumed braking).

    Attributes:
        speed_mps: width for the outward lateral speeds max(0, +-v sin e_psi).
        trig: width for |sin e_psi| and |cos e_psi| in the footprint.
        accel_mps2: width, in m/s^2, for the braking minimum and the square-root floors.
    """

    speed_mps: float = non_negative(0.0)
    trig: float = non_negative(0.0)
    accel_mps2: float = non_negative(0.0)

    @property
    def is_exact(self) -> bool:
        """True when no expression is smoothed."""
        return self.speed_mps == 0.0 and self.trig == 0.0 and self.accel_mps2 == 0.0


@settings
class EnvelopeConfig:
    """Physical and RSS parameters of U_safe = U_fric ∩ U_lon ∩ U_lat (the defaults and why:
    docs/design.md, "The envelope's defaults").

    Attributes:
        response_time_lon_s: rho_lon, longitudinal response time.
        response_accel_mps2: a_bar, worst-case ego acceleration during the response time.
        lead_max_brake_mps2: b_L, the largest braking the lead may apply.
        max_brake_mps2: b_max, the mechanical braking limit.
        margin_base_m: d0, base of the observability margin.
        margin_headway_s: tau, speed-proportional part of the observability margin.
        margin_exponent: alpha in (0, 1], shape of the margin in (1 - o_f).
        standstill_gap_m: d_stop, a gap the proper response never closes.
        friction_margin: f_m in (0, 1], share of mu g the envelope lets the tyres use.
        response_time_lat_s: rho_lat, lateral response time.
        wheelbase_m: L.
        vehicle_length_m: L_v.
        vehicle_width_m: w_v.
        gravity_mps2: g.
        braking_floor_mps2: lower bound on the braking b the RSS distance assumes; only
            reached when the curve ahead already uses the whole friction budget.
        lateral_response_floor_mps2: lower bound on a_y_resp; only reached when the
            longitudinal action already uses the whole friction budget.
        anticipation_braking_share: the share of the friction budget the curve-speed profile
            brakes with (:mod:`vlm_case.envelope.anticipation`). Below 1 so a car that falls
            behind the profile (the actuator lag alone costs about 1 km/h at a snowy curve's
            entry) has braking in reserve to get back under it.
        limit_braking_to_lead: also cap b at b_L (default True). The RSS stopping-distance
            argument is exact only when the ego brakes no harder than the lead can: with
            b > b_L the relative speed can reverse while both brake, and the gap's minimum
            then falls before the final stop (a collision the formula does not see). False
            gives the literal b = min(sqrt(...), b_max).
        smoothing: widths of smooth approximations (exact by default).
    """

    response_time_lon_s: float = non_negative(0.5)
    response_accel_mps2: float = non_negative(1.5)
    lead_max_brake_mps2: float = positive(6.0)
    max_brake_mps2: float = positive(8.0)
    margin_base_m: float = non_negative(5.0)
    margin_headway_s: float = non_negative(1.5)
    margin_exponent: float = within(0.5, 0.0, 1.0, low_inclusive=False)
    standstill_gap_m: float = non_negative(3.0)
    friction_margin: float = within(0.85, 0.0, 1.0, low_inclusive=False)
    response_time_lat_s: float = non_negative(0.3)
    wheelbase_m: float = positive(2.875)
    vehicle_length_m: float = positive(4.7)
    vehicle_width_m: float = positive(1.9)
    gravity_mps2: float = positive(GRAVITY_MPS2)
    braking_floor_mps2: float = positive(0.1)
    lateral_response_floor_mps2: float = positive(0.1)
    anticipation_braking_share: float = within(0.8, 0.0, 1.0, low_inclusive=False)
    limit_braking_to_lead: bool = flag(True)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.smoothing, SmoothingConfig):
            raise ConfigError(f"smoothing: expected SmoothingConfig, got {self.smoothing!r}")
        if self.braking_floor_mps2 > min(self.max_brake_mps2, self.lead_max_brake_mps2):
            raise ConfigError(
                f"braking_floor_mps2: {self.braking_floor_mps2} exceeds the braking limits"
            )

    def exact(self) -> EnvelopeConfig:
        """The same envelope with every smoothing width set to zero."""
        return dataclasses.replace(self, smoothing=SmoothingConfig())
