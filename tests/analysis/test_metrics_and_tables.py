"""The paper's metrics on hand-made logs and summaries, and the tables built from them."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from vlm_case.analysis.aggregate import Stat, cell_metrics
from vlm_case.analysis.tables import (
    MARK,
    TABLES,
    build_table,
    published_values,
    to_csv,
    to_latex,
    to_markdown,
)
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.lateral import clearances_m
from vlm_case.loop.metrics import compute_metrics, time_to_collision_s


def _log(n: int = 5, **columns: object) -> dict[str, np.ndarray]:
    base = {
        "s_m": np.linspace(100.0, 140.0, n),
        "time_s": np.linspace(0.0, 4.0, n),
        "gap_m": np.full(n, np.inf),
        "ttc_s": np.full(n, np.inf),
        "lateral_offset_m": np.zeros(n),
        "footprint_clearance_m": np.full(n, 0.8),
        "speed_mps": np.full(n, 10.0),
        "friction_usage": np.zeros(n),
        "grip_usage": np.zeros(n),
        "fallback": np.zeros(n, dtype=bool),
        "slack_used": np.zeros(n),
    }
    base.update({k: np.asarray(v, dtype=float) for k, v in columns.items()})
    return base


def test_ttc_is_measured_only_while_closing() -> None:
    gap = np.array([30.0, 20.0, 10.0, 10.0, 12.0])
    closing = np.array([5.0, 10.0, 2.0, 0.0, -3.0])  # ego minus lead speed
    ttc = time_to_collision_s(gap, closing)
    assert ttc[:3] == pytest.approx([6.0, 2.0, 5.0])
    assert np.isinf(ttc[3:]).all()  # level or opening: no collision course
    metrics = compute_metrics(_log(gap_m=gap, ttc_s=ttc), np.full(5, 3.5), 1.9)
    assert metrics.min_ttc_s == pytest.approx(2.0)


def test_clearance_uses_the_yawed_footprint() -> None:
    config = EnvelopeConfig()
    straight_left, _ = clearances_m(0.0, 0.0, 3.5, config)
    yawed_left, _ = clearances_m(0.0, 0.3, 3.5, config)
    reach = 0.5 * (config.vehicle_length_m * math.sin(0.3) + config.vehicle_width_m * math.cos(0.3))
    assert straight_left == pytest.approx(1.75 - 0.5 * config.vehicle_width_m, abs=2e-3)
    assert yawed_left == pytest.approx(1.75 - reach, abs=2e-3)
    assert yawed_left < straight_left - 0.5  # the corners reach out further
    # The run's metric is the smallest footprint clearance; the paper's boundary clearance
    # ((w - w_v)/2 - |e_y|) ignores the yaw and is reported beside it.
    log = _log(
        lateral_offset_m=[0.0, 0.2, 0.4, 0.2, 0.0],
        footprint_clearance_m=[0.8, 0.5, -0.1, 0.5, 0.8],
    )
    metrics = compute_metrics(log, np.full(5, 3.5), 1.9)
    assert metrics.min_footprint_clearance_m == pytest.approx(-0.1)
    assert metrics.min_clearance_m == pytest.approx(0.5 * (3.5 - 1.9) - 0.4)
    assert metrics.distance_m == pytest.approx(40.0)


def _summary(outcome: str, distance_m: float, **values: object) -> dict[str, object]:
    return {
        "condition": "C3",
        "controller": "case-mpc",
        "outcome": outcome,
        "paper_outcome": outcome,
        "distance_m": distance_m,
        "min_ttc_s": None,
        "min_clearance_m": 0.5,
        "mean_abs_lateral_offset_m": 0.02,
        "mean_speed_mps": 10.0,
        "mean_gap_m": None,
        "mean_gap_converged_m": None,
        **values,
    }


def test_failures_per_km_over_the_distance_driven() -> None:
    runs = [
        _summary("success", 1500.0, min_ttc_s=4.0, mean_speed_mps=20.0),
        _summary("success", 1500.0, min_ttc_s=2.0, mean_speed_mps=10.0),
        _summary("lane_departure", 400.0, min_ttc_s=0.5, mean_speed_mps=30.0),
        _summary("collision", 600.0, min_ttc_s=0.1),
    ]
    cell = cell_metrics(runs)
    assert cell.runs == 4
    assert cell.successes == 2
    assert cell.success_pct == pytest.approx(50.0)
    assert cell.distance_km == pytest.approx(4.0)
    assert cell.failures_per_km == pytest.approx(0.5)  # 2 failures over 4 km driven
    # TTC: not over the lane departure; over the collision and the successes.
    assert cell.min_ttc_s.n == 3
    assert cell.min_ttc_s.mean == pytest.approx((4.0 + 2.0 + 0.1) / 3)
    # Mean speed over successful runs only, in km/h, population std.
    assert cell.mean_speed_kph.mean == pytest.approx(54.0)
    assert cell.mean_speed_kph.std == pytest.approx(18.0)
    assert cell.outcomes == {"success": 2, "lane_departure": 1, "collision": 1}


def test_a_run_that_never_closes_has_no_ttc() -> None:
    assert Stat.of([None, math.inf, 3.0]) == Stat(3.0, 0.0, 1)
    assert Stat.of([None]).n == 0


def test_the_published_values_are_read_as_printed() -> None:
    table2 = published_values(TABLES[0])
    assert table2[("C3", "base-mpc")]["Success (%)"].mean == pytest.approx(5.56)
    ttc = table2[("C2", "case-mpc")]["Min TTC (s)"]
    assert ttc.mean == pytest.approx(4.76)
    assert ttc.std == pytest.approx(0.17)
    assert table2[("C1", "vlm-mpc")]["Min clearance (m)"].missing
    assert len(published_values(TABLES[2])) == 20  # 5 conditions x 4 controllers


def _table2_runs() -> list[dict[str, object]]:
    runs = []
    for controller, outcome, distance in (
        ("case-mpc", "success", 1000.0),
        ("base-mpc", "lane_departure", 357.0),
    ):
        for ttc in (4.6, 4.8):
            runs.append(_summary(outcome, distance, controller=controller, min_ttc_s=ttc))
    return runs


def test_a_table_marks_where_it_differs_from_the_paper() -> None:
    table = build_table(TABLES[0], _table2_runs())
    assert [(row.condition, row.controller) for row in table.rows] == [
        ("C3", "base-mpc"),
        ("C3", "case-mpc"),
    ]
    base, case = table.rows
    headers = [metric.header for metric in TABLES[0].metrics]
    # CASE: 100 % as published, TTC 4.70 within 4.72 +/- 0.13: no mark.
    assert not case.differs[headers.index("Success (%)")]
    assert not case.differs[headers.index("Min TTC (s)")]
    # Base: 0 % against 5.56 % differs; 2 failures in 0.714 km (2.80 per km) against 2.85
    # per km does not; its clearance 0.5 lies within 0.155 +/- 0.532.
    assert base.differs[headers.index("Success (%)")]
    assert not base.differs[headers.index("Failure/km")]
    assert not base.differs[headers.index("Min clearance (m)")]
    # Lateral error 0.02 m against CASE's 0.0300 +/- 0.0281: within; TTC not measured for
    # Base (lane departures only), so nothing to compare.
    assert base.ours[headers.index("Min TTC (s)")].missing
    markdown = to_markdown(table, beside=True)
    assert "100.00 (100.00) |" in markdown
    assert f"0.00 (5.56) {MARK}" in markdown
    latex = to_latex(table, beside=False)
    assert "\\toprule" in latex
    assert "\\bottomrule" in latex
    assert "$\\pm$" in latex
    rows = list(csv.DictReader(io.StringIO(to_csv(table, beside=True))))
    assert len(rows) == 2 * len(headers)
    assert {row["differs"] for row in rows} <= {"yes", "no"}
