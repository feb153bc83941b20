"""The paper's metrics over a set of runs (the paper's Section 4.4).

From run summaries (what the store holds), per (condition, controller):

- success rate: the share of runs whose outcome is ``success``;
- failures per km: unsuccessful runs over the total distance those runs actually drove
  (each run's own distance, run-up and a failed run's overrun included);
- minimum TTC: each run's smallest time-to-collision while closing, averaged over the runs
  without a lane-keeping failure (lane departure, heading error) that closed on the lead at
  all (a run that never closes has no TTC);
- minimum boundary clearance, mean |e_y|: per run, averaged over all runs;
- mean speed (km/h), mean gap, mean gap after convergence: per run, over successful runs.

Means and standard deviations are over runs; the standard deviation is the population one
(``ddof = 0``), as the paper does not say which it used.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

LANE_KEEPING_FAILURES = frozenset({"lane_departure", "heading_error"})


@dataclass(frozen=True, slots=True)
class Stat:
    """Mean and standard deviation over ``n`` runs (nan when ``n`` is 0)."""

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: Iterable[float | None]) -> Stat:
        """Over the finite ones of ``values``."""
        finite = [float(v) for v in values if v is not None and math.isfinite(v)]
        if not finite:
            return cls(math.nan, math.nan, 0)
        return cls(float(np.mean(finite)), float(np.std(finite)), len(finite))


@dataclass(frozen=True, slots=True)
class CellMetrics:
    """The metrics of one (condition, controller) cell."""

    runs: int
    successes: int
    distance_km: float
    min_ttc_s: Stat
    min_clearance_m: Stat
    mean_abs_lateral_offset_m: Stat
    mean_speed_kph: Stat
    mean_gap_m: Stat
    mean_gap_converged_m: Stat
    outcomes: dict[str, int]
    paper_outcomes: dict[str, int]

    @property
    def success_pct(self) -> float:
        """Success rate in percent."""
        return 100.0 * self.successes / self.runs if self.runs else math.nan

    @property
    def failures_per_km(self) -> float:
        """Unsuccessful runs per km driven."""
        failures = self.runs - self.successes
        return failures / self.distance_km if self.distance_km > 0 else math.nan


def cell_metrics(summaries: list[dict[str, Any]]) -> CellMetrics:
    """The metrics over the runs of one cell (their summaries)."""
    successful = [s for s in summaries if s["outcome"] == "success"]
    kept_lane = [s for s in summaries if s["outcome"] not in LANE_KEEPING_FAILURES]
    speeds = [
        None if s.get("mean_speed_mps") is None else 3.6 * s["mean_speed_mps"] for s in successful
    ]
    return CellMetrics(
        runs=len(summaries),
        successes=len(successful),
        distance_km=sum(float(s["distance_m"]) for s in summaries) / 1000.0,
        min_ttc_s=Stat.of(s.get("min_ttc_s") for s in kept_lane),
        min_clearance_m=Stat.of(s.get("min_clearance_m") for s in summaries),
        mean_abs_lateral_offset_m=Stat.of(s.get("mean_abs_lateral_offset_m") for s in summaries),
        mean_speed_kph=Stat.of(speeds),
        mean_gap_m=Stat.of(s.get("mean_gap_m") for s in successful),
        mean_gap_converged_m=Stat.of(s.get("mean_gap_converged_m") for s in successful),
        outcomes=dict(Counter(str(s["outcome"]) for s in summaries)),
        paper_outcomes=dict(Counter(str(s.get("paper_outcome", s["outcome"])) for s in summaries)),
    )


def by_cell(summaries: Iterable[dict[str, Any]]) -> dict[tuple[str, str], CellMetrics]:
    """:func:`cell_metrics` for every (condition, controller) present."""
    cells: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for summary in summaries:
        cells[(str(summary["condition"]), str(summary["controller"]))].append(summary)
    return {cell: cell_metrics(runs) for cell, runs in cells.items()}
