"""The road ahead as controllers read it from the observation's curvature preview."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.friction_circle import friction_limit_mps2

FloatArray = NDArray[np.float64]

STOP_WINDOW_MARGIN_M = 5.0
"""Extra road, beyond the estimated stopping distance, whose curvature limits the braking."""


def stopping_window_m(
    speed_mps: FloatArray | float, friction: float, envelope: EnvelopeConfig
) -> FloatArray:
    """Road a stop from ``speed_mps`` covers: response distance plus v^2 / (2 f_m mu g)."""
    speed = np.maximum(np.asarray(speed_mps, dtype=np.float64), 0.0)
    limit = float(friction_limit_mps2(friction, envelope))
    return np.asarray(
        speed * envelope.response_time_lon_s + speed**2 / (2.0 * limit) + STOP_WINDOW_MARGIN_M
    )


def curvature_over_window(
    preview_s_m: FloatArray,
    preview_curvature_1pm: FloatArray,
    start_s_m: FloatArray | float,
    window_m: FloatArray | float,
) -> FloatArray:
    """Largest |curvature| between each start and start + window (the current point included).

    This is the curvature a stop beginning there would brake through, which is what the
    envelope's shared-budget braking must leave grip for: a tight curve beyond the stopping
    distance does not limit the stop.
    """
    starts = np.atleast_1d(np.asarray(start_s_m, dtype=np.float64))
    ends = starts + np.asarray(window_m, dtype=np.float64)
    here = np.abs(np.interp(starts, preview_s_m, preview_curvature_1pm))
    inside = (preview_s_m >= starts[:, None]) & (preview_s_m <= ends[:, None])
    ahead = np.where(inside, np.abs(preview_curvature_1pm), 0.0).max(axis=1, initial=0.0)
    return np.asarray(np.maximum(here, ahead), dtype=np.float64)
