"""The shading parameters of one frame, from labels or CARLA-style conditions.

Two steps, both seeded:

1. :func:`sample_conditions` draws CARLA-style conditions that carry a given scene context
   (sun elevation, cloudiness, fog density, rain, wetness, which lights are on), so a model
   trained on the frames sees many looks of each label, never one.
2. :func:`appearance_for` turns conditions into the renderer's parameters (light colours and
   strengths, fog, rain, wet and snow cover) and draws the render-only nuisances (textures,
   roadside density, streetlight spacing and colour, lead colour, camera shake).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vlm_case.context.labels import (
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.sim.camera.weather import CarlaConditions, VehicleLights
from vlm_case.sim.surfaces import SurfaceProfile

Rgb = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Appearance:
    """Everything the shaders need besides geometry (linear RGB; see module docstring)."""

    sun_direction: tuple[float, float, float]
    sun_rgb: Rgb
    ambient_rgb: Rgb
    sky_zenith_rgb: Rgb
    sky_horizon_rgb: Rgb
    fog_extinction_per_m: float
    fog_start_m: float
    fog_rgb: Rgb
    rain: float
    wetness: float
    puddles: float
    snow: float
    headlight: float
    headlight_high: bool
    streetlight: float
    streetlight_spacing_m: float
    streetlight_rgb: Rgb
    tail_lights: float
    exposure: float
    asphalt_rgb: Rgb
    verge_rgb: Rgb
    roadside_density: float
    lead_rgb: Rgb
    jitter_rad: tuple[float, float, float]
    texture_seed: float
    night: bool
    snow_spans_m: tuple[tuple[float, float], ...] = ()
    wet_spans_m: tuple[tuple[float, float], ...] = ()


def _uniform(rng: np.random.Generator, low: float, high: float) -> float:
    return float(rng.uniform(low, high))


def sample_conditions(context: SceneContext, rng: np.random.Generator) -> CarlaConditions:
    """CARLA-style conditions whose labels are ``context`` (varied per draw)."""
    night = context.time_of_day is TimeOfDay.NIGHT
    rain = context.weather is Weather.HEAVY_RAIN
    fog = context.weather is Weather.DENSE_FOG
    if rain:
        cloudiness = _uniform(rng, 85, 100)
    else:
        cloudiness = _uniform(rng, 40, 90) if fog else _uniform(rng, 0, 45)
    if fog:
        fog_density, fog_distance = _uniform(rng, 80, 100), _uniform(rng, 0, 8)
    elif night:
        fog_density, fog_distance = _uniform(rng, 0, 60), _uniform(rng, 60, 120)
    else:
        fog_density, fog_distance = _uniform(rng, 0, 10), _uniform(rng, 0, 20)
    if context.road_surface is RoadSurface.WET:
        wetness, deposits = _uniform(rng, 60, 100), _uniform(rng, 20, 90)
    else:
        wetness, deposits = _uniform(rng, 0, 20), _uniform(rng, 0, 20)
    light = context.illumination_assistance
    streetlights = night and light is IlluminationAssistance.STRONG
    if not night or light is IlluminationAssistance.NONE:
        lights = VehicleLights.OFF
    else:
        lights = VehicleLights.HIGH if rng.random() < 0.5 else VehicleLights.LOW
    return CarlaConditions(
        cloudiness=cloudiness,
        precipitation=_uniform(rng, 70, 100) if rain else 0.0,
        precipitation_deposits=deposits,
        wind_intensity=_uniform(rng, 0, 100),
        sun_azimuth_angle=_uniform(rng, 0, 360),
        sun_altitude_angle=_uniform(rng, -90, -12) if night else _uniform(rng, 12, 80),
        fog_density=fog_density,
        fog_distance=fog_distance,
        wetness=wetness,
        snow=context.road_surface is RoadSurface.SNOW,
        streetlights=streetlights,
        vehicle_lights=lights,
    )


def _scale(rgb: Rgb, factor: float) -> Rgb:
    return (rgb[0] * factor, rgb[1] * factor, rgb[2] * factor)


def _mix(a: Rgb, b: Rgb, t: float) -> Rgb:
    return (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t)


def appearance_for(conditions: CarlaConditions, rng: np.random.Generator) -> Appearance:
    """Renderer parameters for ``conditions``, with the render-only nuisances drawn from ``rng``."""
    c = conditions
    altitude = math.radians(c.sun_altitude_angle)
    azimuth = math.radians(c.sun_azimuth_angle)
    sun_direction = (
        math.cos(altitude) * math.cos(azimuth),
        math.cos(altitude) * math.sin(azimuth),
        math.sin(altitude),
    )
    cloud = c.cloudiness / 100.0
    rain = c.precipitation / 100.0
    # Daylight fades over the last 10 degrees above the horizon.
    day = min(max(c.sun_altitude_angle / 10.0, 0.0), 1.0)
    low_sun = 1.0 - min(max(c.sun_altitude_angle / 40.0, 0.0), 1.0)
    sun_rgb = _scale(_mix((3.2, 3.0, 2.7), (3.0, 2.2, 1.4), low_sun), day * (1.0 - 0.9 * cloud))
    ambient_day = _mix((0.55, 0.62, 0.75), (0.6, 0.62, 0.65), cloud)
    ambient_rgb = _mix((0.004, 0.005, 0.008), ambient_day, day)
    ambient_rgb = _scale(ambient_rgb, 1.0 - 0.35 * rain)
    zenith = _mix(_mix((0.35, 0.6, 1.2), (0.9, 0.92, 0.95), cloud), (0.0, 0.0, 0.002), 1 - day)
    horizon = _mix(_mix((1.3, 1.45, 1.7), (1.1, 1.12, 1.15), cloud), (0.003, 0.004, 0.008), 1 - day)
    streetlight = 1.0 if c.streetlights else 0.0
    if streetlight and day < 1.0:  # sky glow over a lit town
        horizon = _mix(horizon, (0.03, 0.025, 0.02), 1.0 - day)
    fog_rgb = _mix(_scale(horizon, 0.9), (1.3, 1.32, 1.35), 0.5 * day)
    if day < 1.0:
        night_fog = (
            0.015 + 0.05 * streetlight,
            0.015 + 0.04 * streetlight,
            0.02 + 0.03 * streetlight,
        )
        fog_rgb = _mix(night_fog, fog_rgb, day)
    lights_on = c.vehicle_lights is not VehicleLights.OFF
    verge_choices = ((0.16, 0.22, 0.08), (0.22, 0.2, 0.12), (0.14, 0.18, 0.1))
    asphalt = _uniform(rng, 0.09, 0.16)
    sodium = rng.random() < 0.5
    return Appearance(
        sun_direction=sun_direction,
        sun_rgb=sun_rgb,
        ambient_rgb=ambient_rgb,
        sky_zenith_rgb=zenith,
        sky_horizon_rgb=horizon,
        fog_extinction_per_m=c.fog_extinction_per_m,
        fog_start_m=c.fog_distance,
        fog_rgb=fog_rgb,
        rain=rain,
        wetness=max(c.wetness, c.precipitation_deposits) / 100.0,
        puddles=c.precipitation_deposits / 100.0,
        snow=_uniform(rng, 0.75, 1.0) if c.snow else 0.0,
        headlight=_uniform(rng, 0.8, 1.2) if lights_on else 0.0,
        headlight_high=c.vehicle_lights is VehicleLights.HIGH,
        streetlight=streetlight * _uniform(rng, 0.8, 1.3),
        streetlight_spacing_m=_uniform(rng, 28.0, 45.0),
        streetlight_rgb=(1.0, 0.72, 0.4) if sodium else (0.95, 0.97, 1.0),
        tail_lights=1.0 if day < 1.0 else 0.0,
        exposure=(2.0 + (0.45 - 2.0) * day) * _uniform(rng, 0.9, 1.1),
        asphalt_rgb=(asphalt, asphalt, asphalt * _uniform(rng, 0.95, 1.08)),
        verge_rgb=verge_choices[int(rng.integers(len(verge_choices)))],
        roadside_density=_uniform(rng, 0.4, 1.0),
        lead_rgb=tuple(float(v) for v in rng.uniform(0.05, 0.8, size=3)),  # type: ignore[arg-type]
        jitter_rad=(
            float(rng.normal(0.0, 0.004)),
            float(rng.normal(0.0, 0.004)),
            float(rng.normal(0.0, 0.003)),
        ),
        texture_seed=_uniform(rng, 0.0, 100.0),
        night=day < 0.5,
    )


MAX_SURFACE_SPANS = 4
"""The most stretches of one surface a frame can show (the shader's uniform arrays)."""


def with_surfaces(
    appearance: Appearance, profile: SurfaceProfile, rng: np.random.Generator
) -> Appearance:
    """``appearance`` with the road's snow and wetness drawn only where ``profile`` puts them.

    The stretches of snow and of wet road become the appearance's spans (course arc length);
    a surface the conditions did not show gets its look drawn from ``rng`` (snow cover
    0.75-1, or wetness 0.6-1 with puddles), and one the profile never has is removed. The
    appearance's other draws are untouched, so a frame without a profile is as before.

    Raises:
        ValueError: the profile has more than :data:`MAX_SURFACE_SPANS` stretches of one
            surface.
    """
    ends = (*profile.starts_m[1:], math.inf)
    spans: dict[RoadSurface, list[tuple[float, float]]] = {
        RoadSurface.SNOW: [],
        RoadSurface.WET: [],
    }
    for start, end, surface in zip(profile.starts_m, ends, profile.surfaces, strict=True):
        if surface in spans:
            spans[surface].append((-math.inf if start <= 0.0 else start, end))
    for surface, found in spans.items():
        if len(found) > MAX_SURFACE_SPANS:
            raise ValueError(
                f"surfaces: {len(found)} stretches of {surface}; a frame shows at most "
                f"{MAX_SURFACE_SPANS}"
            )
    snow, wetness, puddles = appearance.snow, appearance.wetness, appearance.puddles
    if not spans[RoadSurface.SNOW]:
        snow = 0.0
    elif snow == 0.0:
        snow = _uniform(rng, 0.75, 1.0)
    if not spans[RoadSurface.WET]:
        wetness = puddles = 0.0
    elif wetness < 0.6:
        wetness, puddles = _uniform(rng, 0.6, 1.0), _uniform(rng, 0.2, 0.9)
    return replace(
        appearance,
        snow=snow,
        wetness=wetness,
        puddles=puddles,
        snow_spans_m=tuple(spans[RoadSurface.SNOW]),
        wet_spans_m=tuple(spans[RoadSurface.WET]),
    )
