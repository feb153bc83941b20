"""The scenario catalogue, run keys and run plans."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from dataclasses import replace

import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.constants import KPH
from vlm_case.context.labels import RoadSurface
from vlm_case.experiments.runs import RunSpec, plan_group, plan_runs
from vlm_case.scenarios.catalogue import (
    RouteSpec,
    SurfaceChange,
    group_plan,
    paper_catalogue,
    paper_scenario,
    paper_spec,
)
from vlm_case.scenarios.paper import PAPER_SEEDS, Group
from vlm_case.sim.config import RoadConfig
from vlm_case.sim.lead import LeadProfile
from vlm_case.sim.scenario import ScenarioGroup
from vlm_case.validation import ConfigError, InvalidInputError


def test_the_papers_66_scenarios() -> None:
    specs = paper_catalogue()
    assert len(specs) == 66
    assert len({spec.scenario_id for spec in specs}) == 66
    groups = Counter(spec.group for spec in specs)
    assert groups == {
        ScenarioGroup.NO_LEAD: 18,
        ScenarioGroup.CONSTANT_LEAD: 30,
        ScenarioGroup.LEAD_BRAKING: 18,
    }
    for spec in specs:
        town = spec.route.name
        speeds = (40.0, 50.0, 60.0) if town == "town03" else (70.0, 80.0, 90.0)
        assert spec.swept_speed_kph in speeds
        if spec.group is ScenarioGroup.NO_LEAD:
            assert spec.lead is None
            assert spec.target_speed_mps == pytest.approx(spec.swept_speed_kph * KPH)
        else:
            assert spec.lead is not None
            assert spec.lead.speed_mps == pytest.approx(spec.swept_speed_kph * KPH)
            target = 60.0 if town == "town03" else 90.0
            assert spec.target_speed_mps == pytest.approx(target * KPH)
            braking = spec.group is ScenarioGroup.LEAD_BRAKING
            assert (spec.lead.profile is LeadProfile.BRAKE_TO_STOP) == braking


def test_a_paper_spec_builds_the_scenario_the_simulator_knows() -> None:
    for town, condition, speed in (("town03", "N3", 50.0), ("town04", "C2", 80.0)):
        scenario, route = paper_spec(town, condition, speed).build(RoadConfig())
        expected = paper_scenario(town, condition, speed)
        assert scenario.scenario_id == expected.scenario_id
        assert scenario.context == expected.context
        assert scenario.lead == expected.lead
        assert scenario.conditions == expected.conditions
        assert scenario.friction == expected.friction
        assert route.name == town


def test_surface_changes_are_measured_from_the_routes_start() -> None:
    spec = replace(
        paper_spec("town04", "N1", 70.0),
        surfaces=(SurfaceChange(400.0, RoadSurface.SNOW),),
    )
    scenario, route = spec.build(RoadConfig())
    change = route.route_start_s_m + 400.0
    assert scenario.truth_at(change - 0.1).road_surface is RoadSurface.DRY
    assert scenario.truth_at(change + 0.1).road_surface is RoadSurface.SNOW
    assert scenario.friction.at(change + 1.0) == pytest.approx(0.2)
    # A change before the course's start replaces the starting surface.
    early = replace(spec, surfaces=(SurfaceChange(-500.0, RoadSurface.WET),))
    scenario, _ = early.build(RoadConfig())
    assert scenario.context.road_surface is RoadSurface.WET


def test_group_plans_are_the_papers_tables() -> None:
    config = VlmCaseConfig()
    counts = {group: len(plan_group(group, None, PAPER_SEEDS, config)) for group in Group}
    assert counts[Group.NO_LEAD] == 18 * 3 * 3
    assert counts[Group.CONSTANT_LEAD] == 30 * 4 * 3
    assert counts[Group.LEAD_BRAKING] == 18 * 4 * 3
    assert counts[Group.ABLATION] == 18 * 4 * 3
    # Tables 2 and 5 share Fixed-Envelope and CASE runs; "all" runs each once.
    assert counts[Group.ALL] == 162 + 360 + 18 * 6 * 3
    all_runs = plan_group(Group.ALL, None, PAPER_SEEDS, config)
    assert len({run.key for run in all_runs}) == len(all_runs)
    assert set(group_plan(Group.ALL)[ScenarioGroup.LEAD_BRAKING]) >= set(
        group_plan(Group.ABLATION)[ScenarioGroup.LEAD_BRAKING]
    )


def _spec() -> RunSpec:
    config = VlmCaseConfig()
    return plan_runs([paper_spec("town03", "C3", 40.0)], ("case-mpc",), (1,), config)[0]


def test_a_run_key_digests_everything_that_decides_the_run() -> None:
    spec = _spec()
    assert spec.key == _spec().key
    assert len(spec.key) == 24
    others = [
        replace(spec, seed=2),
        replace(spec, scenario=paper_spec("town03", "C3", 50.0)),
        replace(
            spec,
            config=replace(
                spec.config, controller=replace(spec.config.controller, name="base-mpc")
            ),
        ),
        replace(
            spec,
            config=replace(spec.config, context=replace(spec.config.context, backend="oracle")),
        ),
        replace(
            spec,
            config=replace(
                spec.config, envelope=replace(spec.config.envelope, standstill_gap_m=8.0)
            ),
        ),
    ]
    keys = {spec.key, *(other.key for other in others)}
    assert len(keys) == 1 + len(others)


def test_a_run_key_is_the_same_in_another_process() -> None:
    code = (
        "from vlm_case.config import VlmCaseConfig\n"
        "from vlm_case.scenarios.catalogue import paper_spec\n"
        "from vlm_case.experiments.runs import plan_runs\n"
        "print(plan_runs([paper_spec('town03', 'C3', 40.0)], ('case-mpc',), (1,), "
        "VlmCaseConfig())[0].key)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == _spec().key


def test_a_route_is_keyed_by_its_samples(short_route_csv: object) -> None:
    from pathlib import Path

    text = Path(str(short_route_csv)).read_text(encoding="utf-8")
    a, b = RouteSpec("short", text), RouteSpec("short", text.replace("3.500", "3.600", 1))
    assert a.digest != b.digest
    assert RouteSpec("town03").digest == "town03"
    with pytest.raises(ConfigError, match="not a shipped town"):
        RouteSpec("town99")


def test_a_speed_beyond_the_vehicle_is_refused_when_planned() -> None:
    spec = replace(paper_spec("town04", "N1", 90.0), target_speed_mps=80.0)
    with pytest.raises(InvalidInputError, match="top speed"):
        plan_runs([spec], ("case-mpc",), (0,), VlmCaseConfig())
