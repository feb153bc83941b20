"""User-defined scenarios in YAML: what a valid file gives, and what a bad one is told."""

from __future__ import annotations

from pathlib import Path

import pytest

from vlm_case.cli.main import main
from vlm_case.constants import KPH
from vlm_case.context.labels import RoadSurface, TimeOfDay, Weather
from vlm_case.scenarios.scenario_file import load_scenarios
from vlm_case.sim.lead import LeadBrakeModel, LeadProfile
from vlm_case.sim.scenario import ScenarioGroup
from vlm_case.validation import ConfigError


def test_a_valid_file(scenario_file: Path, short_route_csv: Path) -> None:
    snow, braking = load_scenarios(scenario_file)
    assert snow.scenario_id == "short-dry-then-snow"
    assert snow.group is ScenarioGroup.NO_LEAD
    assert snow.route.name == "short"
    assert snow.route.csv_text == short_route_csv.read_text(encoding="utf-8")
    assert [(c.from_m, c.surface) for c in snow.surfaces] == [(60.0, RoadSurface.SNOW)]
    assert snow.target_speed_mps == pytest.approx(40.0 * KPH)
    assert braking.group is ScenarioGroup.LEAD_BRAKING
    assert braking.lead is not None
    assert braking.lead.profile is LeadProfile.BRAKE_TO_STOP
    assert braking.lead.speed_mps == pytest.approx(30.0 * KPH)
    assert braking.swept_speed_kph == pytest.approx(30.0)


def test_black_ice_is_a_dry_stretch_with_its_own_friction(tmp_path: Path) -> None:
    path = tmp_path / "ice.yaml"
    path.write_text(
        "scenarios:\n"
        "  - id: ice\n    route: town03\n    condition: N1\n    target_speed_kph: 40\n"
        "    surfaces: [{from_m: 100, surface: dry, friction: 0.15}, "
        "{from_m: 200, surface: dry}]\n",
        encoding="utf-8",
    )
    (spec,) = load_scenarios(path)
    assert [(c.surface, c.friction) for c in spec.surfaces] == [
        (RoadSurface.DRY, 0.15),
        (RoadSurface.DRY, None),
    ]
    from vlm_case.sim.config import RoadConfig

    scenario, route = spec.build(RoadConfig())
    start = route.route_start_s_m
    assert scenario.friction.at(start + 50.0) == 0.8
    assert scenario.friction.at(start + 150.0) == 0.15
    assert scenario.friction.at(start + 250.0) == 0.8
    assert scenario.truth_at(start + 150.0).road_surface is RoadSurface.DRY  # looks dry


def test_conditions_set_the_look_and_the_truth(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        "scenarios:\n"
        "  - id: foggy-town04\n"
        "    route: town04\n"
        "    conditions: {preset: HeavyFogNoon}\n"
        "    target_speed_kph: 80\n"
        "    lead: {profile: constant_speed, speed_kph: 70, brake_model: ideal}\n",
        encoding="utf-8",
    )
    (spec,) = load_scenarios(path)
    assert spec.condition_id == "custom"
    assert spec.context.weather is Weather.DENSE_FOG
    assert spec.context.time_of_day is TimeOfDay.DAY
    assert spec.group is ScenarioGroup.CONSTANT_LEAD
    assert spec.lead is not None
    assert spec.lead.brake_model is LeadBrakeModel.IDEAL


GOOD = "  - id: ok\n    route: town03\n    condition: N1\n    target_speed_kph: 40\n"


@pytest.mark.parametrize(
    ("entry", "named"),
    [
        (
            "  - id: a b\n    route: town03\n    condition: N1\n    target_speed_kph: 40\n",
            r"scenarios\[0\]\.id",
        ),
        (
            "  - route: town03\n    condition: N1\n    target_speed_kph: 40\n",
            r"scenarios\[0\]\.id: missing",
        ),
        (GOOD.replace("40", "-5"), r"scenarios\[0\]\.target_speed_kph: must be > 0"),
        (GOOD.replace("40", "fast"), r"scenarios\[0\]\.target_speed_kph: expected a number"),
        (GOOD.replace("town03", "town99"), r"scenarios\[0\]\.route: 'town99'"),
        (GOOD.replace("N1", "Z9"), r"scenarios\[0\]\.condition: 'Z9'"),
        (GOOD + "    colour: red\n", r"scenarios\[0\]: unknown key\(s\) colour"),
        (GOOD + "    surfaces: [{from_m: 10, surface: ice}]\n", r"surfaces\[0\]\.surface: 'ice'"),
        (
            GOOD + "    surfaces: [{from_m: 90, surface: wet}, {from_m: 10, surface: dry}]\n",
            "strictly increase",
        ),
        (
            GOOD + "    surfaces: [{from_m: 10, surface: dry, friction: 0}]\n",
            r"surfaces\[0\]\.friction",
        ),
        (
            GOOD + "    surfaces: [{from_m: 10, surface: dry, friction: icy}]\n",
            r"surfaces\[0\]\.friction: expected a number",
        ),
        (
            GOOD + "    surfaces: [{from_m: 10, surface: dry, grip: 1}]\n",
            r"surfaces\[0\]: expected from_m, surface and optionally friction",
        ),
        (GOOD + "    lead: {profile: brake_to_stop}\n", r"lead\.speed_kph: missing"),
        (GOOD + "    lead: {speed_kph: 30, brake_mps2: -1}\n", r"lead\.brake_mps2"),
        (GOOD + "    lead: {speed_kph: 30, profile: swerve}\n", r"lead\.profile: 'swerve'"),
        (GOOD + "    lead: {speed_kph: 30, wings: 2}\n", r"lead: unknown key\(s\) wings"),
        (
            GOOD.replace("route: town03", "route: {csv: missing.csv}"),
            r"scenarios\[0\]\.route: .*missing\.csv",
        ),
        (
            GOOD.replace("condition: N1", "conditions: {preset: Mars}"),
            r"conditions\.preset: 'Mars'",
        ),
        (
            GOOD.replace("condition: N1", "conditions: {fog_density: 500}"),
            r"conditions\.fog_density",
        ),
        (GOOD + GOOD, "'ok' is used twice"),
    ],
)
def test_a_bad_entry_is_named(tmp_path: Path, entry: str, named: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("scenarios:\n" + entry, encoding="utf-8")
    with pytest.raises(ConfigError, match=named):
        load_scenarios(path)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("scenarios: []\n", "non-empty list"),
        ("scenario: []\n", r"unknown key\(s\) scenario"),
        ("scenarios:\n  - 3\n", r"scenarios\[0\]: expected a mapping"),
        ("scenarios: [\n", "YAML"),
    ],
)
def test_a_bad_file_is_named(tmp_path: Path, text: str, named: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=named):
        load_scenarios(path)


def test_the_command_line_exits_2_naming_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("scenarios:\n" + GOOD.replace("40", "-5"), encoding="utf-8")
    code = main(["experiment", "run", "--scenarios", str(path), "--store", str(tmp_path / "store")])
    assert code == 2
    error = capsys.readouterr().err
    assert "scenarios[0].target_speed_kph" in error
    assert str(path) in error
    assert not (tmp_path / "store").exists()
