"""The perception-error study: its plan, its statistics, its section, and a quick run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from vlm_case.analysis.sections import study_sections, write_section
from vlm_case.cli.main import main
from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends.config import SurrogateErrorMode
from vlm_case.experiments.studies.perception import (
    ACCURACIES,
    CellResult,
    PerceptionCell,
    ScenarioSet,
    plan_study,
    tolerances,
    wilson_interval,
)


def test_the_full_plan_sweeps_every_mode_level_and_safeguard() -> None:
    planned = plan_study(VlmCaseConfig(), (0,), quick=False)
    keys = {item.run.key for item in planned}
    assert len(keys) >= 500  # the target size
    for item in planned:
        surrogate = item.run.config.context.surrogate
        assert item.run.config.context.backend == "surrogate"
        assert item.run.controller == "case-mpc"
        assert item.run.config.context.safeguard.enabled is item.cell.safeguard
        assert surrogate.error_mode is item.cell.mode
        misread = {
            SurrogateErrorMode.UNIFORM: {"road_surface", "weather", "time_of_day", "illumination"},
            SurrogateErrorMode.SNOW_AS_DRY: {"road_surface"},
            SurrogateErrorMode.FOG_AS_CLEAR: {"weather"},
        }[item.cell.mode]
        for field in ("road_surface", "weather", "time_of_day", "illumination"):
            expected = item.cell.accuracy if field in misread else 1.0
            assert getattr(surrogate, f"{field}_accuracy") == expected
    accuracy_levels = {
        (item.cell.mode, item.cell.accuracy) for item in planned if item.cell.sweep == "accuracy"
    }
    for mode in SurrogateErrorMode:
        assert {a for m, a in accuracy_levels if m is mode and a < 1} == set(ACCURACIES[1:])
    fog = [item for item in planned if item.scenario_set == ScenarioSet.FOG_BRAKING]
    assert fog
    assert all(item.run.scenario.lead is not None for item in fog)
    assert all(item.run.scenario.context.weather.value == "dense_fog" for item in fog)


def test_wilson_intervals_hold_the_rate_and_shrink_with_runs() -> None:
    assert all(math.isnan(v) for v in wilson_interval(0, 0))
    low, high = wilson_interval(10, 10)
    assert high == 1.0
    assert 0.65 < low < 0.75  # 0.722 for 10 of 10
    small = wilson_interval(5, 10)
    large = wilson_interval(50, 100)
    assert small[0] < large[0] < 0.5 < large[1] < small[1]


def _result(accuracy: float, successes: int, safeguard: bool = False) -> CellResult:
    mode = SurrogateErrorMode.UNIFORM if accuracy == 1.0 else SurrogateErrorMode.SNOW_AS_DRY
    cell = PerceptionCell("accuracy", mode, accuracy, 1.24, 0.1, safeguard)
    return CellResult(cell, "set", 4, successes, wilson_interval(successes, 4), 0.0, 1.0, {})


def test_tolerance_is_where_the_first_failure_appears() -> None:
    results = [_result(1.0, 4), _result(0.95, 4), _result(0.9, 3), _result(0.8, 4), _result(0.6, 1)]
    (found,) = tolerances(results)
    assert found.holds_to == 0.95
    assert found.first_failure == 0.9
    (clean,) = tolerances([_result(1.0, 4), _result(0.6, 4)])
    assert (clean.holds_to, clean.first_failure) == (0.6, None)
    (broken,) = tolerances([_result(1.0, 3), _result(0.6, 4)])
    assert (broken.holds_to, broken.first_failure) == (None, 1.0)


def test_a_section_replaces_itself_and_keeps_the_rest(tmp_path: Path) -> None:
    report = tmp_path / "REPORT.md"
    report.write_text("# Report\n\nmine\n")
    write_section(report, "perception", "## first")
    write_section(report, "other", "## other")
    write_section(report, "perception", "## second")
    text = report.read_text()
    assert text.startswith("# Report\n\nmine\n")
    assert "## first" not in text
    assert text.index("## second") < text.index("## other")
    assert [s.splitlines()[1] for s in study_sections(report)] == ["## second", "## other"]


def test_the_quick_study_runs_into_a_store_and_a_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "study"
    argv = ["study", "perception", "--quick", "--out", str(out), "--workers", "2", "--no-progress"]
    assert main([*argv, "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert data["runs"] == 6
    assert data["executed"] == 6
    assert (out / "store" / "store.duckdb").is_file()
    rows = (out / "perception_study.csv").read_text().splitlines()
    assert len(rows) == 1 + 6
    assert (out / "figures" / "perception_accuracy.png").stat().st_size > 1000
    report = (out / "REPORT.md").read_text()
    assert "how wrong may perception be" in report
    assert "![perception_latency](figures/perception_latency.png)" in report
    # Again: nothing to run, the same section, once.
    assert main([*argv, "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (again["executed"], again["skipped"]) == (0, 6)
    assert (out / "REPORT.md").read_text().count("<!-- study:perception -->") == 1
