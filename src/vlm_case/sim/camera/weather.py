"""Conditions as CARLA states them: weather parameters plus our snow flag and light settings.

:class:`CarlaConditions` holds CARLA's ``WeatherParameters`` fields (same names and ranges),
the snow overlay the paper adds on top of CARLA (CARLA has no snow), whether streetlights are
on and the ego's own lights. :func:`labels_for` reads the scene-context labels a correct model
would report for them (the project's labelling rule). :data:`PRESETS` are CARLA 0.9.16's own
values (``carla.WeatherParameters.ClearNoon`` etc., MIT licence); ``HeavyFogNoon`` is ours,
as the paper's scenario files name a ``HeavyFog`` that CARLA does not define. The paper's
conditions in these terms are in :mod:`vlm_case.scenarios.paper`.
"""

from __future__ import annotations

import enum
import math

from vlm_case.context.labels import (
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.validation import ConfigError, settings, within

FOG_EXTINCTION_MAX_PER_M = 0.06
"""Extinction coefficient at fog_density 100 (a visibility 3 / sigma of 50 m); it scales with
the square of fog_density / 100, so CARLA's thin night haze (60 beyond 75 m) stays clear."""

DENSE_FOG_VISIBILITY_M = 150.0
"""Below this visibility (fog_distance + 3 / sigma) the weather reads as dense fog."""

RAIN_PRECIPITATION = 50.0
WET_LEVEL = 50.0


class VehicleLights(enum.StrEnum):
    """The ego's headlights."""

    OFF = "off"  # no headlights
    LOW = "low"  # dipped beams (a short, low reach)
    HIGH = "high"  # main beams (a long reach)


@settings
class CarlaConditions:
    """CARLA's weather parameters plus the snow overlay and light settings (all validated)."""

    cloudiness: float = within(5.0, 0.0, 100.0)
    precipitation: float = within(0.0, 0.0, 100.0)
    precipitation_deposits: float = within(0.0, 0.0, 100.0)
    wind_intensity: float = within(10.0, 0.0, 100.0)
    sun_azimuth_angle: float = within(-1.0, -360.0, 360.0)
    sun_altitude_angle: float = within(45.0, -90.0, 90.0)
    fog_density: float = within(2.0, 0.0, 100.0)
    fog_distance: float = within(0.75, 0.0, 10_000.0)
    fog_falloff: float = within(0.1, 0.0, 10.0)
    wetness: float = within(0.0, 0.0, 100.0)
    snow: bool = False
    streetlights: bool = False
    vehicle_lights: VehicleLights = VehicleLights.OFF

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle_lights, VehicleLights):
            raise ConfigError(f"vehicle_lights: expected one of {', '.join(VehicleLights)}")

    @property
    def fog_extinction_per_m(self) -> float:
        """sigma of the fog beyond ``fog_distance`` (see FOG_EXTINCTION_MAX_PER_M)."""
        return FOG_EXTINCTION_MAX_PER_M * (self.fog_density / 100.0) ** 2

    @property
    def visibility_m(self) -> float:
        """Distance at which the fog leaves 5 % contrast."""
        sigma = self.fog_extinction_per_m
        return math.inf if sigma <= 0.0 else self.fog_distance + 3.0 / sigma


CLEAR_NOON = CarlaConditions()
HARD_RAIN_NOON = CarlaConditions(
    cloudiness=100.0,
    precipitation=100.0,
    precipitation_deposits=90.0,
    wind_intensity=100.0,
    fog_density=7.0,
)
CLEAR_NIGHT = CarlaConditions(
    sun_altitude_angle=-90.0, fog_density=60.0, fog_distance=75.0, fog_falloff=1.0
)
HARD_RAIN_NIGHT = CarlaConditions(
    cloudiness=100.0,
    precipitation=100.0,
    precipitation_deposits=90.0,
    wind_intensity=100.0,
    sun_altitude_angle=-90.0,
    fog_density=100.0,
    wetness=100.0,
)
HEAVY_FOG_NOON = CarlaConditions(cloudiness=60.0, fog_density=100.0, fog_distance=2.0)

PRESETS: dict[str, CarlaConditions] = {
    "ClearNoon": CLEAR_NOON,
    "HardRainNoon": HARD_RAIN_NOON,
    "ClearNight": CLEAR_NIGHT,
    "HardRainNight": HARD_RAIN_NIGHT,
    "HeavyFogNoon": HEAVY_FOG_NOON,
}


def labels_for(conditions: CarlaConditions) -> SceneContext:
    """The scene context a correct model reports for these conditions.

    Surface: snow under the overlay, wet when the road's wetness or deposits reach 50, else
    dry. Weather: heavy rain when precipitation reaches 50, else dense fog when visibility is
    under 150 m, else clear. Time: day while the sun is above the horizon. Illumination (night
    only; the prompt's tie-break gives ``none`` by day): strong with streetlights, partial with
    the ego's lights alone, none in the dark.
    """
    c = conditions
    if c.snow:
        surface = RoadSurface.SNOW
    elif max(c.wetness, c.precipitation_deposits) >= WET_LEVEL:
        surface = RoadSurface.WET
    else:
        surface = RoadSurface.DRY
    if c.precipitation >= RAIN_PRECIPITATION:
        weather = Weather.HEAVY_RAIN
    elif c.visibility_m < DENSE_FOG_VISIBILITY_M:
        weather = Weather.DENSE_FOG
    else:
        weather = Weather.CLEAR
    day = c.sun_altitude_angle > 0.0
    if day:
        light = IlluminationAssistance.NONE
    elif c.streetlights:
        light = IlluminationAssistance.STRONG
    elif c.vehicle_lights is not VehicleLights.OFF:
        light = IlluminationAssistance.PARTIAL
    else:
        light = IlluminationAssistance.NONE
    return SceneContext(surface, weather, TimeOfDay.DAY if day else TimeOfDay.NIGHT, light)
