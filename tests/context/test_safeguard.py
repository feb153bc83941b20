"""The safeguard: tighten at once, relax only after confirmation, per field group."""

from __future__ import annotations

from dataclasses import replace

import pytest

from vlm_case.context.config import MappingConfig, SafeguardConfig
from vlm_case.context.labels import RoadSurface, SceneContext, TimeOfDay, Weather
from vlm_case.context.mapping import to_parameters
from vlm_case.context.safeguard import Group, Safeguard, most_conservative_context
from vlm_case.scenarios.paper import get_condition

SNOW = get_condition("C3").context  # snow, clear night, strong light
DRY = replace(SNOW, road_surface=RoadSurface.DRY)
SURE = dict.fromkeys(("road_surface", "weather", "time_of_day", "illumination_assistance"), 0.95)


def _guard(**settings: object) -> Safeguard:
    return Safeguard(SafeguardConfig(**settings), MappingConfig())  # type: ignore[arg-type]


def test_the_conservative_context_has_the_smallest_mu_and_o_f() -> None:
    context = most_conservative_context(MappingConfig())
    theta = to_parameters(context)
    assert context.road_surface is RoadSurface.SNOW
    assert context.time_of_day is TimeOfDay.NIGHT
    assert theta.friction_coeff == 0.2
    assert theta.observability == pytest.approx(1.0 / 3.0)


def test_a_single_wrong_dry_answer_on_snow_does_not_relax() -> None:
    guard = _guard()
    guard.accept(SNOW, SURE)  # the first answer replaces the placeholder
    decision = guard.accept(DRY, SURE)
    assert guard.context == SNOW
    assert decision.held == ((Group.SURFACE, 1),)
    guard.accept(SNOW, SURE)  # the next answer disagrees: the count starts again
    guard.accept(DRY, SURE)
    assert guard.context == SNOW
    guard.accept(DRY, SURE)  # two in a row: confirmed
    assert guard.context == DRY


def test_a_single_snow_answer_on_dry_tightens_at_once() -> None:
    guard = _guard()
    guard.accept(DRY, SURE)
    decision = guard.accept(SNOW, SURE)
    assert guard.context == SNOW
    assert decision.applied == (Group.SURFACE,)


def test_the_groups_relax_independently() -> None:
    guard = _guard()
    foggy_snow = replace(SNOW, weather=Weather.DENSE_FOG)
    guard.accept(foggy_snow, SURE)
    clear_dry = replace(SNOW, road_surface=RoadSurface.DRY, weather=Weather.CLEAR)
    guard.accept(clear_dry, SURE)
    assert guard.context == foggy_snow  # both relaxations wait
    # Now the fog lifts for good but the surface answer flips back to snow.
    guard.accept(replace(SNOW, weather=Weather.CLEAR), SURE)
    assert guard.context == SNOW  # visibility relaxed (2nd clear), surface never confirmed


def test_a_low_confidence_answer_does_not_count_toward_relaxing() -> None:
    guard = _guard(relax_min_confidence=0.9)
    guard.accept(SNOW, SURE)
    unsure = {**SURE, "road_surface": 0.6}
    for _ in range(3):
        guard.accept(DRY, unsure)
    assert guard.context == SNOW
    guard.accept(DRY, SURE)
    guard.accept(DRY, SURE)
    assert guard.context == DRY


def test_off_gives_the_raw_answers_and_the_first_answer_may_need_confirming() -> None:
    raw = _guard(enabled=False)
    raw.accept(SNOW, SURE)
    raw.accept(DRY, SURE)
    assert raw.context == DRY
    strict = _guard(confirm_first_answer=True)
    strict.accept(DRY, SURE)
    assert strict.context == most_conservative_context(MappingConfig())
    strict.accept(DRY, SURE)
    assert strict.context == DRY


def test_after_a_reset_relaxing_takes_confirmation() -> None:
    guard = _guard()
    guard.accept(DRY, SURE)
    guard.reset()  # the context went stale
    conservative = most_conservative_context(MappingConfig())
    assert guard.context == conservative
    guard.accept(DRY, SURE)
    assert guard.context == conservative
    guard.accept(DRY, SURE)
    assert guard.context == DRY


def test_bad_settings_are_rejected() -> None:
    from vlm_case.validation import ConfigError

    with pytest.raises(ConfigError, match="relax_confirmations"):
        SafeguardConfig(relax_confirmations=0)
    with pytest.raises(ConfigError, match="relax_min_confidence"):
        SafeguardConfig(relax_min_confidence=1.5)
    assert isinstance(SNOW, SceneContext)
