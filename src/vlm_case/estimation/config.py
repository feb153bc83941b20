"""The friction estimate's settings (the ``context.friction_estimate`` section of the tree).

The section sits under ``context`` in the configuration tree because the estimate is a second
source of the mu the context pipeline hands the controller; its class lives here, beside the
estimator that reads it.
"""

from __future__ import annotations

from vlm_case.validation import flag, non_negative, positive, settings, within


@settings
class FrictionEstimateConfig:
    """The friction estimate from the car's dynamics (:mod:`vlm_case.estimation.friction`).

    Off by default (the paper's system has none). On, the tyres overrule the context's mu
    where they contradict it: less grip at once, more grip once it has held for the
    safeguard's confirmation time (``relax_confirmations x period_s``; at once with the
    safeguard off).

    Attributes:
        enabled: whether the estimate clips the context's mu.
        confidence: the posterior's two-sided interval that gives the bounds.
        model_error: std of the nominal tyre model's error, in force per unit load.
        min_force: a channel (an axle's longitudinal or lateral force per unit load) below
            this is not read unless its slip is twice what the force would take on the
            initial slope and four times its noise (a sliding tyre): far from its peak a
            tyre's slope does not depend on mu.
        error_correlation_s: how long the model's and the sensors' errors stay alike;
            the readings within it count as one (each weighs period / this).
        drift_per_sqrt_m: how fast grip may change along the road: the std of mu's random
            walk per square-root metre driven (0.01: 0.1 after 100 m).
        min_speed_mps: below this no reading is taken (slips are ill-defined at a crawl).
        speed_noise_mps, wheel_speed_noise_radps, yaw_rate_noise_radps, side_slip_noise_rad,
            imu_noise_mps2: the sensors' noise stds (the side slip: an ESC observer's).
    """

    enabled: bool = flag(False)
    confidence: float = within(0.95, 0.5, 1.0, high_inclusive=False)
    model_error: float = positive(0.01)
    min_force: float = within(0.1, 0.0, 1.0)
    error_correlation_s: float = positive(0.5)
    drift_per_sqrt_m: float = positive(0.01)
    min_speed_mps: float = positive(5.0)
    speed_noise_mps: float = non_negative(0.02)
    wheel_speed_noise_radps: float = non_negative(0.02)
    yaw_rate_noise_radps: float = non_negative(0.002)
    side_slip_noise_rad: float = non_negative(0.005)
    imu_noise_mps2: float = non_negative(0.05)
