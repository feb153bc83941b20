"""The mapping Phi: friction table, visibility scores and their validation."""

from __future__ import annotations

import itertools

import pytest

from vlm_case.context import (
    IlluminationAssistance,
    MappingConfig,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
    most_conservative_parameters,
    to_parameters,
)
from vlm_case.context.config import FrictionTableConfig, WeatherScoresConfig
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.scenarios.paper import CONDITIONS, get_condition
from vlm_case.validation import ConfigError, from_mapping

ALL_CONTEXTS = [
    SceneContext(*labels)
    for labels in itertools.product(RoadSurface, Weather, TimeOfDay, IlluminationAssistance)
]


def test_paper_friction_values() -> None:
    for surface, mu in ((RoadSurface.DRY, 0.8), (RoadSurface.WET, 0.4), (RoadSurface.SNOW, 0.2)):
        context = SceneContext(surface, Weather.CLEAR, TimeOfDay.DAY, IlluminationAssistance.NONE)
        assert to_parameters(context).friction_coeff == mu


def test_paper_observability_of_the_lead_braking_conditions() -> None:
    assert to_parameters(get_condition("C1").context).observability == 1.0
    assert to_parameters(get_condition("C2").context).observability == pytest.approx(0.5)
    assert to_parameters(get_condition("C3").context).observability == pytest.approx(5 / 6)
    assert to_parameters(get_condition("C3").context).observability == pytest.approx(
        0.833, abs=5e-4
    )


def test_constant_lead_conditions_order_as_the_paper_gaps() -> None:
    o_f = {cid: to_parameters(CONDITIONS[cid].context).observability for cid in CONDITIONS}
    assert o_f["L1"] > o_f["L3"] > o_f["L2"] > o_f["L4"] > o_f["L5"]
    assert [round(o_f[c], 3) for c in ("L1", "L3", "L2", "L4", "L5")] == [
        1.0,
        0.833,
        0.75,
        0.667,
        0.5,
    ]


def test_illumination_counts_only_at_night() -> None:
    for surface, weather in itertools.product(RoadSurface, Weather):
        by_day = {
            to_parameters(SceneContext(surface, weather, TimeOfDay.DAY, light)).observability
            for light in IlluminationAssistance
        }
        assert len(by_day) == 1
        at_night = [
            to_parameters(SceneContext(surface, weather, TimeOfDay.NIGHT, light)).observability
            for light in IlluminationAssistance
        ]
        assert at_night == sorted(at_night)  # none < partial < strong


@pytest.mark.parametrize("context", ALL_CONTEXTS, ids=lambda c: "-".join(c.to_json_dict().values()))
def test_every_context_maps_into_the_valid_range(context: SceneContext) -> None:
    theta = to_parameters(context)
    assert 0.0 < theta.friction_coeff <= 1.0
    assert 0.0 <= theta.observability <= 1.0


def test_most_conservative_parameters_are_the_minimum_over_all_contexts() -> None:
    worst = most_conservative_parameters()
    thetas = [to_parameters(context) for context in ALL_CONTEXTS]
    assert worst.friction_coeff == min(t.friction_coeff for t in thetas) == 0.2
    assert worst.observability == pytest.approx(min(t.observability for t in thetas))
    assert worst.observability == pytest.approx(1 / 3)


def test_recalibrated_tables_are_used() -> None:
    config = from_mapping(
        MappingConfig, {"friction": {"dry": 0.9, "snow": 0.15}, "weather": {"dense_fog": 0.2}}
    )
    fog = SceneContext(
        RoadSurface.SNOW, Weather.DENSE_FOG, TimeOfDay.DAY, IlluminationAssistance.NONE
    )
    theta = to_parameters(fog, config)
    assert theta.friction_coeff == 0.15
    assert theta.observability == pytest.approx(0.6)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"friction": {"dry": 0.0}}, r"friction\.dry: must be in \(0.0, 1.0\]"),
        ({"friction": {"wet": 1.5}}, r"friction\.wet"),
        ({"friction": {"snow": float("nan")}}, r"friction\.snow: must be finite"),
        ({"friction": {"dry": 0.3}}, r"dry >= wet >= snow"),
        ({"friction": {"ice": 0.1}}, r"friction: unknown key\(s\) ice"),
        ({"weather": {"clear": -0.1}}, r"weather\.clear"),
        ({"weather": {"clear": "high"}}, r"weather\.clear: expected a number"),
        ({"visibility": {}}, r"unknown key\(s\) visibility"),
    ],
)
def test_bad_tables_are_rejected_naming_the_field(data: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_mapping(MappingConfig, data)


def test_tables_validate_on_direct_construction_too() -> None:
    with pytest.raises(ConfigError, match="dry"):
        FrictionTableConfig(dry=-1.0)
    with pytest.raises(ConfigError, match="heavy_rain"):
        WeatherScoresConfig(heavy_rain=2.0)
    with pytest.raises(ConfigError, match="observability"):
        EnvelopeParameters(0.5, float("nan"))


def test_conditions_lookup() -> None:
    assert get_condition("c3").context.road_surface is RoadSurface.SNOW
    with pytest.raises(ValueError, match="unknown condition 'X9'"):
        get_condition("X9")
    assert len(CONDITIONS) == 11
