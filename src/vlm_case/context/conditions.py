"""The paper's evaluation conditions (N1-N3, L1-L5, C1-C3) as scene contexts.

Each condition is defined in the paper's supplementary scenario files by its CARLA weather,
lighting and road surface together with the context a perfect model would report; that
expected context is what this table holds (the files' ``snow_slush`` surface is our ``snow``).
"""

from __future__ import annotations

from dataclasses import dataclass

from vlm_case.context.labels import (
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)


@dataclass(frozen=True, slots=True)
class Condition:
    """One named evaluation condition of the paper."""

    condition_id: str
    description: str
    context: SceneContext


def _condition(
    condition_id: str,
    description: str,
    surface: RoadSurface,
    weather: Weather,
    time: TimeOfDay,
    light: IlluminationAssistance,
) -> Condition:
    return Condition(condition_id, description, SceneContext(surface, weather, time, light))


_DAY, _NIGHT = TimeOfDay.DAY, TimeOfDay.NIGHT
_NONE = IlluminationAssistance.NONE
_PARTIAL = IlluminationAssistance.PARTIAL
_STRONG = IlluminationAssistance.STRONG

CONDITIONS: dict[str, Condition] = {
    c.condition_id: c
    for c in (
        _condition("N1", "dry, clear noon", RoadSurface.DRY, Weather.CLEAR, _DAY, _NONE),
        _condition("N2", "wet, hard rain, noon", RoadSurface.WET, Weather.HEAVY_RAIN, _DAY, _NONE),
        _condition(
            "N3", "snow and slush, clear noon", RoadSurface.SNOW, Weather.CLEAR, _DAY, _NONE
        ),
        _condition("L1", "clear day", RoadSurface.DRY, Weather.CLEAR, _DAY, _NONE),
        _condition("L2", "fog, day", RoadSurface.DRY, Weather.DENSE_FOG, _DAY, _NONE),
        _condition(
            "L3", "clear night, strong light", RoadSurface.DRY, Weather.CLEAR, _NIGHT, _STRONG
        ),
        _condition(
            "L4", "clear night, partial light", RoadSurface.DRY, Weather.CLEAR, _NIGHT, _PARTIAL
        ),
        _condition("L5", "clear night, no light", RoadSurface.DRY, Weather.CLEAR, _NIGHT, _NONE),
        _condition("C1", "dry, clear day", RoadSurface.DRY, Weather.CLEAR, _DAY, _NONE),
        _condition(
            "C2",
            "wet, heavy rain, night, partial light",
            RoadSurface.WET,
            Weather.HEAVY_RAIN,
            _NIGHT,
            _PARTIAL,
        ),
        _condition(
            "C3",
            "snow, clear night, strong light",
            RoadSurface.SNOW,
            Weather.CLEAR,
            _NIGHT,
            _STRONG,
        ),
    )
}
"""The paper's conditions by id."""


def get_condition(condition_id: str) -> Condition:
    """Look up a condition by id (e.g. ``"C3"``), with a clear error for unknown ids."""
    try:
        return CONDITIONS[condition_id.upper()]
    except KeyError:
        raise ValueError(
            f"unknown condition {condition_id!r}; known: {', '.join(CONDITIONS)}"
        ) from None
