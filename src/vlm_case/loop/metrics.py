"""Per-run metrics (the paper's Section 4.4), computed from a run's log.

The log of a failed run includes its overrun (driven until the paper's end of a failed run),
so every metric is measured over the stretch the paper measures: the boundary clearance of
a lane departure is negative, as the paper reports.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

SLACK_TOL = 1e-6
"""Slack below this counts as none (solver tolerance)."""


@dataclass(frozen=True, slots=True)
class RunMetrics:
    """What one run measured.

    Attributes:
        distance_m: distance driven (run-up included).
        duration_s: simulated time.
        min_ttc_s: smallest time-to-collision while closing on the lead (inf if never).
        min_clearance_m: smallest (w - w_v)/2 - |e_y| (the paper's boundary clearance;
            negative = crossed).
        min_footprint_clearance_m: smallest clearance of the yawed footprint to an edge.
        mean_abs_lateral_offset_m: mean |e_y|.
        mean_speed_mps: mean speed.
        mean_gap_m: mean gap while a lead was present (nan without one).
        mean_gap_converged_m: mean gap over the second half of the run (nan without a lead).
        max_friction_usage: largest share of the envelope's budget on the true road,
            f_m mu_true g, that the acting action demanded.
        max_grip_usage: the same as a share of the road's whole grip, mu_true g.
        fallback_steps: control steps where a fallback replaced the controller's action.
        slack_steps: steps whose plan used slack on the softened envelope rows (> 1e-6).
        max_slack_used: the largest total slack of one step's plan.
    """

    distance_m: float
    duration_s: float
    min_ttc_s: float
    min_clearance_m: float
    min_footprint_clearance_m: float
    mean_abs_lateral_offset_m: float
    mean_speed_mps: float
    mean_gap_m: float
    mean_gap_converged_m: float
    max_friction_usage: float
    max_grip_usage: float
    fallback_steps: int
    slack_steps: int
    max_slack_used: float

    def to_json(self) -> dict[str, Any]:
        """JSON-ready values (inf and nan become None)."""
        return {
            key: (value if isinstance(value, int) or math.isfinite(value) else None)
            for key, value in asdict(self).items()
        }


def time_to_collision_s(gap_m: FloatArray, closing_speed_mps: FloatArray) -> FloatArray:
    """gap / closing speed where the ego closes on the lead, inf elsewhere."""
    closing = closing_speed_mps > 1e-6
    safe = np.where(closing, closing_speed_mps, 1.0)
    return np.where(closing & np.isfinite(gap_m), gap_m / safe, np.inf)


def compute_metrics(
    log: dict[str, FloatArray], lane_width_m: FloatArray, width_m: float
) -> RunMetrics:
    """Metrics of a run from its per-step log columns."""
    s = log["s_m"]
    gap = log["gap_m"]
    ttc = log["ttc_s"]
    lead_present = np.isfinite(gap)
    half = len(s) // 2
    later = lead_present[half:]
    clearance = 0.5 * (lane_width_m - width_m) - np.abs(log["lateral_offset_m"])
    return RunMetrics(
        distance_m=float(s[-1] - s[0]) if len(s) else 0.0,
        duration_s=float(log["time_s"][-1]) if len(s) else 0.0,
        min_ttc_s=float(np.min(ttc)) if len(s) else math.inf,
        min_clearance_m=float(np.min(clearance)) if len(s) else math.nan,
        min_footprint_clearance_m=float(np.min(log["footprint_clearance_m"]))
        if len(s)
        else math.nan,
        mean_abs_lateral_offset_m=float(np.mean(np.abs(log["lateral_offset_m"]))),
        mean_speed_mps=float(np.mean(log["speed_mps"])),
        mean_gap_m=float(np.mean(gap[lead_present])) if lead_present.any() else math.nan,
        mean_gap_converged_m=float(np.mean(gap[half:][later])) if later.any() else math.nan,
        max_friction_usage=float(np.max(log["friction_usage"])) if len(s) else math.nan,
        max_grip_usage=float(np.max(log["grip_usage"])) if len(s) else math.nan,
        fallback_steps=int(np.count_nonzero(log["fallback"])),
        slack_steps=int(np.count_nonzero(log["slack_used"] > SLACK_TOL)),
        max_slack_used=float(np.max(log["slack_used"], initial=0.0)),
    )
