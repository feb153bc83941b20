"""Surfaces along the road: per-stretch friction, what is in view, and their validation."""

from __future__ import annotations

from dataclasses import replace

import pytest

from vlm_case.context.config import ContextConfig
from vlm_case.context.labels import RoadSurface
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.config import SurfaceFrictionConfig
from vlm_case.sim.surfaces import SurfaceProfile
from vlm_case.validation import ConfigError

DRY, WET, SNOW = RoadSurface.DRY, RoadSurface.WET, RoadSurface.SNOW
TABLE = SurfaceFrictionConfig()


def test_a_stretch_may_override_the_worlds_friction() -> None:
    profile = SurfaceProfile((0.0, 100.0, 200.0), (DRY, DRY, WET), (None, 0.15, None))
    friction = profile.friction(TABLE)
    assert [friction.at(s) for s in (50.0, 150.0, 250.0)] == [0.8, 0.15, 0.4]
    # What is in view is the labels: black ice does not show.
    assert profile.least_grip_over(50.0, 180.0, TABLE) is DRY


def test_the_least_grip_in_view() -> None:
    profile = SurfaceProfile((0.0, 100.0, 120.0), (DRY, SNOW, WET))
    assert profile.least_grip_over(10.0, 50.0, TABLE) is DRY
    assert profile.least_grip_over(70.0, 110.0, TABLE) is SNOW
    assert profile.least_grip_over(110.0, 110.0, TABLE) is SNOW
    assert profile.least_grip_over(130.0, 500.0, TABLE) is WET
    with pytest.raises(ConfigError, match="before start"):
        profile.least_grip_over(50.0, 10.0, TABLE)


def test_the_truth_ahead_sees_the_snow_before_the_wheels_do() -> None:
    scenario = paper_scenario("town03", "N1", 40.0)
    changed = replace(scenario, surfaces=SurfaceProfile((0.0, 300.0), (DRY, SNOW)))
    assert changed.truth_ahead(270.0, 0.0) == changed.truth_at(270.0)
    assert changed.truth_at(270.0).road_surface is DRY
    assert changed.truth_ahead(270.0, 40.0).road_surface is SNOW
    assert changed.truth_ahead(250.0, 40.0).road_surface is DRY


@pytest.mark.parametrize(
    ("frictions", "named"),
    [((0.1,), "one per stretch"), ((None, 0.0), r"frictions\[1\]"), ((None, 2.0), "frictions")],
)
def test_bad_overrides_are_named(frictions: tuple[float | None, ...], named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        SurfaceProfile((0.0, 100.0), (DRY, DRY), frictions)


def test_the_lookahead_setting_is_checked() -> None:
    with pytest.raises(ConfigError, match="oracle_lookahead_m"):
        ContextConfig(oracle_lookahead_m=-1.0)
