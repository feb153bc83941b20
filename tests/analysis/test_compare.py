"""Comparing two stores' runs: matched by what they are, every changed verdict listed."""

from __future__ import annotations

import math
from typing import Any

import pytest

from vlm_case.analysis.compare import by_run, compare_records, comparison_text
from vlm_case.validation import InvalidInputError


def _record(
    scenario: str, controller: str, seed: int, outcome: str, **metrics: Any
) -> dict[str, Any]:
    return {
        "scenario_id": scenario,
        "controller": controller,
        "seed": seed,
        "context_backend": "classifier",
        "outcome": outcome,
        "paper_outcome": metrics.pop("paper_outcome", outcome),
        "key": f"{scenario}-{controller}-{seed}-{len(metrics)}",
        **metrics,
    }


def test_changed_verdicts_missing_runs_and_metric_shifts_are_all_reported() -> None:
    before = by_run(
        [
            _record("a", "case-mpc", 0, "success", min_ttc_s=2.0, min_clearance_m=0.5),
            _record("a", "base-mpc", 0, "collision", min_ttc_s=0.0),
            _record("b", "case-mpc", 0, "success", min_ttc_s=None),
            _record("c", "case-mpc", 1, "success"),
        ],
        "before",
    )
    after = by_run(
        [
            _record("a", "case-mpc", 0, "success", min_ttc_s=2.5, min_clearance_m=0.4),
            _record("a", "base-mpc", 0, "unsafe_stop", paper_outcome="collision", min_ttc_s=0.1),
            _record("b", "case-mpc", 0, "success", min_ttc_s=math.inf),
            _record("d", "case-mpc", 2, "success"),
        ],
        "after",
    )
    comparison = compare_records(before, after)
    assert comparison.common == 3
    assert comparison.only_before == [("c", "case-mpc", 1, "classifier")]
    assert comparison.only_after == [("d", "case-mpc", 2, "classifier")]
    (change,) = comparison.changed  # the paper's verdict did not change
    assert (change.run[:2], change.field, change.before, change.after) == (
        ("a", "base-mpc"),
        "outcome",
        "collision",
        "unsafe_stop",
    )
    assert comparison.successes == {"base-mpc": (0, 0, 1), "case-mpc": (2, 2, 2)}
    ttc = next(s for s in comparison.shifts if s.name == "min_ttc_s")
    assert ttc.runs == 2  # None and inf have no difference
    assert ttc.max_abs == pytest.approx(0.5)
    assert ttc.worst_run is not None
    assert ttc.worst_run[:2] == ("a", "case-mpc")
    assert ttc.median_abs == pytest.approx(0.3)
    text = comparison_text(comparison, "A", "B")
    assert "outcome changed in 1 (33.3 %)" in text
    assert "a base-mpc seed 0 (classifier) outcome: collision -> unsafe_stop" in text


def test_a_store_compared_with_itself_differs_nowhere() -> None:
    records = [_record("a", "case-mpc", s, "success", min_ttc_s=1.0 + s) for s in range(3)]
    runs = by_run(records, "x")
    comparison = compare_records(runs, runs)
    assert comparison.common == 3
    assert comparison.changed == []
    assert all(s.max_abs == 0.0 for s in comparison.shifts if s.runs)


def test_a_run_stored_in_two_variants_is_refused_by_name() -> None:
    twice = [_record("a", "case-mpc", 0, "success"), _record("a", "case-mpc", 0, "collision")]
    with pytest.raises(InvalidInputError, match="my-store: run a/case-mpc/0/classifier"):
        by_run(twice, "my-store")
