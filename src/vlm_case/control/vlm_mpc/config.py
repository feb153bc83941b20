"""VLM-MPC's settings and its context-to-parameter table (readable without CasADi)."""

from __future__ import annotations

from dataclasses import field

from vlm_case.context.labels import TimeOfDay, Weather
from vlm_case.control.pure_pursuit.config import PurePursuitConfig
from vlm_case.validation import count, negative, non_negative, positive, settings


@settings
class VlmMpcChoiceConfig:
    """What VLM-MPC's model answers for a context (its ``[Q, R, Q_h, v_des, h]``)."""

    speed_weight: float = non_negative(1.0)
    accel_weight: float = non_negative(1.0)
    headway_weight: float = non_negative(0.5)
    speed_factor: float = positive(1.0)
    headway_s: float = positive(2.6)


@settings
class VlmMpcTableConfig:
    """Context -> choice: clear days keep the defaults; rain, fog and night lengthen the
    headway a little. No entry looks at the road surface: VLM-MPC has no friction model."""

    clear_day: VlmMpcChoiceConfig = field(default_factory=VlmMpcChoiceConfig)
    adverse_weather: VlmMpcChoiceConfig = field(
        default_factory=lambda: VlmMpcChoiceConfig(headway_s=2.8, speed_factor=0.95)
    )
    night: VlmMpcChoiceConfig = field(default_factory=lambda: VlmMpcChoiceConfig(headway_s=2.7))

    def choose(self, weather: Weather, time_of_day: TimeOfDay) -> VlmMpcChoiceConfig:
        """The choice for a weather and time of day."""
        if weather is not Weather.CLEAR:
            return self.adverse_weather
        if time_of_day is TimeOfDay.NIGHT:
            return self.night
        return self.clear_day


@settings
class VlmMpcConfig:
    """VLM-MPC's fixed settings (the published ones as defaults).

    Attributes:
        horizon_steps, step_s: the longitudinal QP's horizon.
        standstill_m, min_headway_s: standstill distance and the hard minimum headway.
        accel_min_mps2, accel_max_mps2: its acceleration limits (-3, 2.5).
        accel_rate_weight, slack_weight: smoothness weight and the headway row's slack cost.
        accel_lag_s: actuator lag in its prediction (derived from the vehicle in the tree).
        follow_range_m: it follows a lead closer than this.
        table: context -> desired speed factor, headway and weights.
        steering: the pure-pursuit tracker that steers (its wheelbase derived from the
            vehicle in the tree).
    """

    horizon_steps: int = count(20, 2)
    step_s: float = positive(0.2)
    standstill_m: float = non_negative(4.2)
    min_headway_s: float = positive(1.0)
    accel_min_mps2: float = negative(-3.0)
    accel_max_mps2: float = positive(2.5)
    accel_rate_weight: float = non_negative(1.0)
    accel_lag_s: float = positive(0.2)
    slack_weight: float = positive(1e4)
    follow_range_m: float = positive(120.0)
    table: VlmMpcTableConfig = field(default_factory=VlmMpcTableConfig)
    steering: PurePursuitConfig = field(default_factory=PurePursuitConfig)
