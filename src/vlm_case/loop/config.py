"""The ``loop`` section of the configuration tree: how a run is simulated (readable without
loading the simulator)."""

from __future__ import annotations

from vlm_case.validation import non_negative, positive, settings


@settings
class LoopConfig:
    """How a run is simulated: clocks, start, preview, timeout, seeded noise.

    Attributes:
        control_period_s: controller period (20 Hz).
        plant_dt_s: RK4 step of the plant (1 kHz).
        start_s_m: where the ego starts on the run-up (at rest, lane centre).
        start_gap_m: initial bumper-to-bumper spacing to the lead.
        preview_horizon_m: how far ahead the observation previews the lane curvature (300 m:
            the envelope's anticipation needs a curve in view a stopping distance beyond
            the MPC's horizon; see :mod:`vlm_case.envelope.anticipation`).
        preview_step_m: spacing of the preview samples.
        timeout_factor: a run times out after this many times the route time at target speed
            (plus 30 s).
        failure_overrun_s: after a lane departure or a heading error, drive on for at most
            this long, until the paper's end of a failed run (see
            :func:`vlm_case.loop.outcome.paper_failure`); 0 ends the run at once.
        offset_jitter_m: std of the initial lateral offset (per seed).
        spacing_jitter_m: std of the initial spacing to the lead (per seed).
        gap_noise_m, offset_noise_m, heading_noise_rad, speed_noise_mps: sensor noise stds.
    """

    control_period_s: float = positive(0.05)
    plant_dt_s: float = positive(0.001)
    start_s_m: float = non_negative(10.0)
    start_gap_m: float = non_negative(30.0)
    preview_horizon_m: float = positive(300.0)
    preview_step_m: float = positive(5.0)
    timeout_factor: float = positive(3.0)
    failure_overrun_s: float = non_negative(3.0)
    offset_jitter_m: float = non_negative(0.05)
    spacing_jitter_m: float = non_negative(1.0)
    gap_noise_m: float = non_negative(0.1)
    offset_noise_m: float = non_negative(0.01)
    heading_noise_rad: float = non_negative(0.002)
    speed_noise_mps: float = non_negative(0.05)
