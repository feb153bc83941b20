"""The scene context: four categorical fields a camera can resolve (paper Eq. 4).

The JSON keys and label strings are exactly those a model is asked to emit, so the enum
values double as the wire format.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any


class RoadSurface(enum.StrEnum):
    """What the pavement is covered with; it sets the friction coefficient."""

    DRY = "dry"  # bare pavement
    WET = "wet"  # water on it (the labelling rule: wetness or deposits of 50 or more)
    SNOW = "snow"  # snow or slush on it (the files' snow_slush)


class Weather(enum.StrEnum):
    """What the atmosphere between the camera and the road ahead holds."""

    CLEAR = "clear"  # nothing that hides the road (light rain or haze included)
    HEAVY_RAIN = "heavy_rain"  # rain that veils the view
    DENSE_FOG = "dense_fog"  # fog that ends the view within about 150 m


class TimeOfDay(enum.StrEnum):
    """Whether ambient light is daylight."""

    DAY = "day"  # the sun above the horizon
    NIGHT = "night"  # the sun below it: only artificial light


class IlluminationAssistance(enum.StrEnum):
    """Artificial light that supports forward perception (streetlights, high beams)."""

    NONE = "none"  # no artificial light (and every daytime scene, by the prompt's tie-break)
    PARTIAL = "partial"  # the ego's own headlights alone
    STRONG = "strong"  # streetlights


@dataclass(frozen=True, slots=True)
class SceneContext:
    """One discrete scene context ``c = [c_s, c_w, c_d, c_l]`` (paper Eq. 4)."""

    road_surface: RoadSurface
    weather: Weather
    time_of_day: TimeOfDay
    illumination_assistance: IlluminationAssistance

    def __post_init__(self) -> None:
        for name, kind in FIELD_TYPES.items():
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise TypeError(f"{name}: expected {kind.__name__}, got {value!r}")

    @classmethod
    def from_labels(
        cls,
        road_surface: str,
        weather: str,
        time_of_day: str,
        illumination_assistance: str,
    ) -> SceneContext:
        """Build a context from label strings, raising ``ValueError`` naming a bad label."""
        values = {
            "road_surface": road_surface,
            "weather": weather,
            "time_of_day": time_of_day,
            "illumination_assistance": illumination_assistance,
        }
        converted: dict[str, Any] = {}
        for name, label in values.items():
            kind = FIELD_TYPES[name]
            try:
                converted[name] = kind(label)
            except ValueError:
                allowed = ", ".join(member.value for member in kind)
                raise ValueError(f"{name}: {label!r} is not one of {allowed}") from None
        return cls(**converted)

    def to_json_dict(self) -> dict[str, str]:
        """The context as the JSON object a model is asked to answer."""
        return {name: str(getattr(self, name)) for name in FIELD_TYPES}


FIELD_TYPES: dict[str, type[enum.StrEnum]] = {
    "road_surface": RoadSurface,
    "weather": Weather,
    "time_of_day": TimeOfDay,
    "illumination_assistance": IlluminationAssistance,
}
"""The four context fields in the order of the output schema, with their label types."""


ALL_CONTEXTS: tuple[SceneContext, ...] = tuple(
    SceneContext(surface, weather, time, light)
    for surface in RoadSurface
    for weather in Weather
    for time in TimeOfDay
    for light in IlluminationAssistance
)
"""Every combination of the four fields' labels (consistent with the camera or not)."""
