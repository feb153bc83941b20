"""CARLA-style conditions: validation, the paper's presets and their labels."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from vlm_case.context.labels import (
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.scenarios.paper import CONDITIONS
from vlm_case.scenarios.scenario_file import conditions_from_mapping
from vlm_case.sim.camera.appearance import sample_conditions
from vlm_case.sim.camera.weather import CarlaConditions, labels_for
from vlm_case.validation import ConfigError, from_mapping


@pytest.mark.parametrize("condition_id", sorted(CONDITIONS))
def test_the_paper_conditions_carry_their_expected_labels(condition_id: str) -> None:
    assert labels_for(CONDITIONS[condition_id].look) == CONDITIONS[condition_id].context


ALL_CONTEXTS = [
    SceneContext(*combo)
    for combo in itertools.product(RoadSurface, Weather, TimeOfDay, IlluminationAssistance)
    if combo[2] is TimeOfDay.NIGHT or combo[3] is IlluminationAssistance.NONE
]


@pytest.mark.parametrize("context", ALL_CONTEXTS, ids=str)
def test_sampled_conditions_carry_the_context_they_were_drawn_for(context: SceneContext) -> None:
    rng = np.random.default_rng(7)
    draws = [sample_conditions(context, rng) for _ in range(20)]
    assert all(labels_for(draw) == context for draw in draws)
    # ... and they vary: a model cannot learn one look per label.
    assert len({draw.sun_azimuth_angle for draw in draws}) == 20


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"fog_density": 120.0}, "fog_density"),
        ({"sun_altitude_angle": -100.0}, "sun_altitude_angle"),
        ({"wetness": float("nan")}, "wetness"),
    ],
)
def test_out_of_range_parameters_are_named(changes: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        CarlaConditions(**changes)  # type: ignore[arg-type]


def test_mappings_are_read_strictly() -> None:
    conditions = from_mapping(
        CarlaConditions, {"precipitation": 80.0, "vehicle_lights": "high", "snow": True}
    )
    assert labels_for(conditions).weather is Weather.HEAVY_RAIN
    with pytest.raises(ConfigError, match=r"unknown key\(s\) fog"):
        from_mapping(CarlaConditions, {"fog": 1.0})
    with pytest.raises(ConfigError, match="vehicle_lights"):
        from_mapping(CarlaConditions, {"vehicle_lights": "dazzling"})


def test_a_preset_with_overrides_reads_as_its_labels() -> None:
    conditions = conditions_from_mapping(
        {"preset": "HardRainNight", "snow": True, "vehicle_lights": "low"}
    )
    assert conditions.precipitation == 100.0  # from the preset
    assert labels_for(conditions) == SceneContext(
        RoadSurface.SNOW, Weather.HEAVY_RAIN, TimeOfDay.NIGHT, IlluminationAssistance.PARTIAL
    )
    assert conditions_from_mapping({"preset": "C3"}) == CONDITIONS["C3"].look
    with pytest.raises(ConfigError, match="preset: 'Foo'"):
        conditions_from_mapping({"preset": "Foo"})
    with pytest.raises(ConfigError, match="wetness"):
        conditions_from_mapping({"preset": "ClearNoon", "wetness": 300.0})
