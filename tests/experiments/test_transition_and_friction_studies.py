"""The surface-transition and friction-estimate studies: their plans, measures and quick runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vlm_case.cli.main import main
from vlm_case.config import VlmCaseConfig
from vlm_case.context.labels import RoadSurface
from vlm_case.experiments.studies import friction, transitions
from vlm_case.experiments.studies.transitions import (
    CURVE_CURVATURE_1PM,
    VIEW_RANGE_M,
    Arm,
    Direction,
    Transition,
    first_curve,
)
from vlm_case.loop.log_schema import RunLog
from vlm_case.sim.config import RoadConfig
from vlm_case.sim.route import load_route


@pytest.mark.parametrize("town", ["town03", "town04"])
def test_each_town_has_a_curve(town: str) -> None:
    route = load_route(town)
    curve = first_curve(route)
    assert route.route_start_s_m <= curve.start_s_m < curve.peak_s_m < curve.end_s_m
    assert curve.peak_curvature_1pm > CURVE_CURVATURE_1PM
    assert abs(route.curvature_at(np.array([curve.start_s_m - 2.0]))[0]) <= CURVE_CURVATURE_1PM


@pytest.mark.parametrize("direction", list(Direction))
def test_a_transition_changes_the_surface_before_the_curve(direction: Direction) -> None:
    route = load_route("town04")
    spec = Transition("town04", direction, 50.0).spec(route)
    scenario, _ = spec.build(RoadConfig(), route)
    curve = first_curve(route)
    before, after = direction.surfaces
    assert scenario.surface_profile.starts_m[1] == pytest.approx(curve.start_s_m - 50.0)
    assert scenario.truth_at(curve.start_s_m - 51.0).road_surface is before
    assert scenario.truth_at(curve.start_s_m - 49.0).road_surface is after


def test_the_arms_differ_only_in_where_the_context_comes_from() -> None:
    base = VlmCaseConfig()
    camera, view, oracle, wheels = (arm.config(base).context for arm in Arm)
    assert camera.backend == "classifier"
    assert (view.backend, view.oracle_lookahead_m) == ("oracle", VIEW_RANGE_M)
    assert (oracle.backend, oracle.oracle_lookahead_m, oracle.period_s) == ("oracle", 0.0, 2.0)
    assert wheels.period_s == base.loop.control_period_s
    assert wheels.backend == "oracle"


def _log(s: np.ndarray, speed_kph: np.ndarray, mu: np.ndarray, labels: list[str]) -> RunLog:
    return {
        "s_m": s,
        "speed_mps": speed_kph / 3.6,
        "mu_true": mu,
        "context_in_force": np.array(labels, dtype=object),
        "footprint_clearance_m": np.linspace(0.8, 0.3, s.size),
    }


def test_a_runs_measures_come_from_its_log() -> None:
    route = load_route("town03")
    curve = first_curve(route)
    planned = transitions.plan_study(VlmCaseConfig(), (0,), quick=True)[0]
    change = route.route_start_s_m + planned.run.scenario.surfaces[0].from_m
    s = np.linspace(0.0, curve.end_s_m + 20.0, 2001)
    speed = np.full(s.size, 36.0)
    mu = np.where(s < change, 0.8, 0.2)
    switch = change - 5.0  # the context took snow 5 m before the wheels reached it
    labels = ["snow/clear/day/none" if x >= switch else "dry/clear/day/none" for x in s]
    labels[0] = "snow/clear/day/none"  # the conservative start does not count
    measures = transitions.measure_run(
        planned, {"outcome": "success"}, _log(s, speed, mu, labels), route
    )
    assert measures.switch_m == pytest.approx(-5.0, abs=0.5)
    assert measures.speed_at_curve_kph == pytest.approx(36.0)
    limit = 3.6 * np.sqrt(0.2 * 9.81 / curve.peak_curvature_1pm)
    assert measures.curve_limit_kph == pytest.approx(limit)
    assert measures.peak_speed_ratio == pytest.approx(36.0 / limit, rel=1e-3)
    assert measures.min_clearance_m == pytest.approx(0.3)
    short = transitions.measure_run(
        planned,
        {"outcome": "lane_departure"},
        _log(s[:100], speed[:100], mu[:100], labels[:100]),
        route,
    )
    assert np.isnan(short.speed_at_curve_kph)
    assert np.isnan(short.switch_m)


def test_the_friction_studys_black_ice_looks_dry() -> None:
    route = load_route("town04")
    spec = friction.black_ice_curve_spec("town04", route, 100.0)
    scenario, _ = spec.build(RoadConfig(), route)
    curve = first_curve(route)
    inside = curve.start_s_m - 50.0
    assert scenario.friction.at(inside) == friction.BLACK_ICE_FRICTION
    assert scenario.friction.at(curve.end_s_m + 10.0) == 0.8
    assert scenario.truth_at(inside).road_surface is RoadSurface.DRY
    arms = {arm: arm.config(VlmCaseConfig(), friction.Case.SNOW_AS_DRY) for arm in friction.Arm}
    assert arms[friction.Arm.REFERENCE].context.backend == "oracle"
    assert arms[friction.Arm.WRONG].context.surrogate.road_surface_accuracy == 0.0
    assert not arms[friction.Arm.WRONG].context.friction_estimate.enabled
    assert arms[friction.Arm.WRONG_WITH_ESTIMATE].context.friction_estimate.enabled


def test_where_the_tyres_overruled_the_context() -> None:
    planned = friction.plan_study(VlmCaseConfig(), (0,), quick=True)[-1]
    s = np.linspace(0.0, 300.0, 301)
    mu = np.where(s < 100.0, 0.8, 0.15)
    loop = np.where(s < 130.0, 0.8, 0.2)
    log = {"s_m": s, "mu_true": mu, "mu_loop": loop, "mu_context": np.full(s.size, 0.8)}
    measures = friction.measure_run(planned, {"outcome": "success", "min_ttc_s": None}, log)
    assert measures.overruled_m == pytest.approx(30.0)
    assert measures.mu_error == pytest.approx((30 * 0.65 + 171 * 0.05) / 201, rel=1e-6)
    assert np.isnan(measures.min_ttc_s)


@pytest.mark.parametrize(
    ("study", "runs", "csv", "heading"),
    [
        ("transitions", 2, "transitions_study.csv", "does the car slow before the snow"),
        ("friction", 3, "friction_study.csv", "a friction estimate that checks the camera"),
    ],
)
def test_the_quick_study_runs_and_resumes(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    study: str,
    runs: int,
    csv: str,
    heading: str,
) -> None:
    out = tmp_path / study
    argv = ["study", study, "--quick", "--seeds", "0", "--out", str(out), "--no-progress"]
    assert main([*argv, "--workers", "2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (data["runs"], data["executed"], data["errors"]) == (runs, runs, 0)
    assert len((out / csv).read_text().splitlines()) >= 2
    report = (out / "REPORT.md").read_text()
    assert heading in report
    assert f"<!-- study:{study} -->" in report
    assert any(p.endswith(".png") for p in data["files"])
    assert main([*argv, "--json"]) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (again["executed"], again["skipped"]) == (0, runs)
    assert (out / "REPORT.md").read_text().count(f"<!-- study:{study} -->") == 1
