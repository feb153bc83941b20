"""The reference pure-pursuit controller's gains and limits (``controller.pure_pursuit``, and
VLM-MPC's lateral tracker ``controller.vlm_mpc.steering``)."""

from __future__ import annotations

from vlm_case.validation import negative, non_negative, positive, settings


@settings
class PurePursuitConfig:
    """Gains and limits of the reference controller.

    Attributes:
        wheelbase_m: L (in the configuration tree, derived from the vehicle).
        lookahead_time_s, min_lookahead_m: look-ahead distance l_d = max(l_min, t_la v).
        speed_gain_per_s, speed_integral_gain_per_s2: the PI speed loop.
        accel_min_mps2, accel_max_mps2, steer_max_rad: command limits.
        standstill_gap_m, time_gap_s: the desired gap behind a lead, d_0 + t_h v.
        gap_gain_per_s: how fast the speed target closes a gap error.
    """

    wheelbase_m: float = positive(2.875)
    lookahead_time_s: float = positive(0.8)
    min_lookahead_m: float = positive(5.0)
    speed_gain_per_s: float = non_negative(1.0)
    speed_integral_gain_per_s2: float = non_negative(0.1)
    accel_min_mps2: float = negative(-8.0)
    accel_max_mps2: float = positive(3.0)
    steer_max_rad: float = positive(0.5)
    standstill_gap_m: float = non_negative(5.0)
    time_gap_s: float = non_negative(1.5)
    gap_gain_per_s: float = non_negative(0.3)
