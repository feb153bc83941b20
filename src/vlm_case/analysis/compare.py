"""Two stores of the same runs side by side: which outcomes changed, and by how much the
metrics moved (``vlm-case experiment compare``).

Runs are matched by what they are (scenario, controller, seed, context backend), not by their
keys: a key digests the whole configuration and the results version, so the point of a
comparison (another solver, another version of the code) gives every run a new key.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from vlm_case.validation import InvalidInputError

RunId = tuple[str, str, int, str]
"""scenario id, controller, seed, context backend."""

OUTCOME_FIELDS = ("outcome", "paper_outcome")
"""The verdicts compared: ours and the paper's definition."""

METRICS = (
    "min_ttc_s",
    "min_clearance_m",
    "min_footprint_clearance_m",
    "mean_abs_lateral_offset_m",
    "mean_speed_mps",
    "mean_gap_converged_m",
    "max_friction_usage",
    "duration_s",
    "fallback_steps",
)
"""The summary metrics whose shifts a comparison reports."""


@dataclass(frozen=True)
class OutcomeChange:
    """One run whose verdict differs between the two stores."""

    run: RunId
    field: str
    before: str
    after: str


@dataclass(frozen=True)
class MetricShift:
    """How far one metric moved over the runs both stores give it a finite value."""

    name: str
    runs: int
    median_abs: float
    max_abs: float
    worst_run: RunId | None


@dataclass(frozen=True)
class StoreComparison:
    """What two stores of the same runs disagree on.

    Attributes:
        common: runs in both stores.
        only_before, only_after: runs in one store only.
        changed: verdicts that differ, per run and verdict field.
        successes: per controller, successful runs of the common ones (before, after, of).
        shifts: per metric, the absolute differences over the common runs.
    """

    common: int
    only_before: list[RunId]
    only_after: list[RunId]
    changed: list[OutcomeChange]
    successes: dict[str, tuple[int, int, int]]
    shifts: list[MetricShift]

    def changed_runs(self, field: str = "outcome") -> list[OutcomeChange]:
        """The changes of one verdict field."""
        return [change for change in self.changed if change.field == field]

    def to_json(self) -> dict[str, Any]:
        """Plain values for ``--json``."""
        return {
            "common": self.common,
            "only_before": [list(run) for run in self.only_before],
            "only_after": [list(run) for run in self.only_after],
            "changed": [
                {"run": list(c.run), "field": c.field, "before": c.before, "after": c.after}
                for c in self.changed
            ],
            "successes": {k: list(v) for k, v in self.successes.items()},
            "shifts": [
                {
                    "name": s.name,
                    "runs": s.runs,
                    "median_abs": s.median_abs,
                    "max_abs": s.max_abs,
                    "worst_run": None if s.worst_run is None else list(s.worst_run),
                }
                for s in self.shifts
            ],
        }


def run_id(record: dict[str, Any]) -> RunId:
    """What a stored run is, whatever its key."""
    return (
        str(record["scenario_id"]),
        str(record["controller"]),
        int(record["seed"]),
        str(record["context_backend"]),
    )


def by_run(records: Iterable[dict[str, Any]], store: str) -> dict[RunId, dict[str, Any]]:
    """``records`` by :func:`run_id`.

    Raises:
        InvalidInputError: a run stored in several variants (solvers, versions), which a
            comparison could not tell apart.
    """
    out: dict[RunId, dict[str, Any]] = {}
    for record in records:
        run = run_id(record)
        if run in out:
            raise InvalidInputError(
                f"{store}: run {'/'.join(map(str, run))} is stored in several variants "
                "(another solver, configuration or results version); compare stores of one "
                "sweep each"
            )
        out[run] = record
    return out


def _finite(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def _shift(name: str, pairs: list[tuple[RunId, float, float]]) -> MetricShift:
    if not pairs:
        return MetricShift(name, 0, math.nan, math.nan, None)
    differences = [(abs(after - before), run) for run, before, after in pairs]
    worst, worst_run = max(differences, key=lambda item: item[0])
    median = statistics.median(d for d, _ in differences)
    return MetricShift(name, len(pairs), median, worst, worst_run)


def compare_records(
    before: dict[RunId, dict[str, Any]], after: dict[RunId, dict[str, Any]]
) -> StoreComparison:
    """Compare two stores' runs (each from :func:`by_run`)."""
    common = sorted(before.keys() & after.keys())
    changed = [
        OutcomeChange(run, field, str(before[run].get(field)), str(after[run].get(field)))
        for run in common
        for field in OUTCOME_FIELDS
        if before[run].get(field) != after[run].get(field)
    ]
    successes: dict[str, tuple[int, int, int]] = {}
    for controller in sorted({run[1] for run in common}):
        runs = [run for run in common if run[1] == controller]
        ok_before = sum(before[run]["outcome"] == "success" for run in runs)
        ok_after = sum(after[run]["outcome"] == "success" for run in runs)
        successes[controller] = (ok_before, ok_after, len(runs))
    shifts = []
    for name in METRICS:
        pairs = []
        for run in common:
            a, b = _finite(before[run].get(name)), _finite(after[run].get(name))
            if a is not None and b is not None:
                pairs.append((run, a, b))
        shifts.append(_shift(name, pairs))
    return StoreComparison(
        common=len(common),
        only_before=sorted(before.keys() - after.keys()),
        only_after=sorted(after.keys() - before.keys()),
        changed=changed,
        successes=successes,
        shifts=shifts,
    )


def comparison_text(comparison: StoreComparison, before: str, after: str) -> str:
    """The comparison as a few lines of text."""
    outcome = comparison.changed_runs("outcome")
    share = len(outcome) / comparison.common if comparison.common else 0.0
    lines = [
        f"before: {before}",
        f"after:  {after}",
        f"{comparison.common} runs in both ({len(comparison.only_before)} only before, "
        f"{len(comparison.only_after)} only after); outcome changed in {len(outcome)} "
        f"({100 * share:.1f} %)",
    ]
    for change in comparison.changed:
        scenario, controller, seed, backend = change.run
        lines.append(
            f"  {scenario} {controller} seed {seed} ({backend}) {change.field}: "
            f"{change.before} -> {change.after}"
        )
    lines.append("successes (before -> after, of the runs in both):")
    for controller, (ok_before, ok_after, runs) in comparison.successes.items():
        lines.append(f"  {controller:22s} {ok_before:4d} -> {ok_after:4d} of {runs}")
    lines.append("metric shifts |after - before| (median, max, where):")
    for shift in comparison.shifts:
        if shift.worst_run is None:
            continue
        where = f"{shift.worst_run[0]} {shift.worst_run[1]} seed {shift.worst_run[2]}"
        lines.append(
            f"  {shift.name:28s} {shift.median_abs:9.4f} {shift.max_abs:9.4f}  {where} "
            f"({shift.runs} runs)"
        )
    return "\n".join(lines)
