"""What the camera's shaders are given for one frame: the features compiled in (defines) and
the uniforms of the scene pass and the post pass.

The scene pass's defines switch on only the features a condition uses (wet, snow, headlights,
streetlights), the post pass's likewise (fog, rain, the sun), because llvmpipe pays for both
sides of a branch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vlm_case.sim.camera.appearance import MAX_SURFACE_SPANS, Appearance
from vlm_case.sim.camera.mount import CameraMount, CameraPose, projection_matrix, view_matrix
from vlm_case.sim.camera.scene import LAMP_HEIGHT_M, SceneLayout
from vlm_case.sim.route import Route

LOW_BEAM = (math.radians(-4.0), 32.0)
HIGH_BEAM = (math.radians(-0.8), 110.0)
"""Headlight aim (pitch) and reach (m)."""


def _switched_on(features: tuple[tuple[str, bool], ...]) -> tuple[str, ...]:
    """The names of the features that are on, in order."""
    return tuple(name for name, on in features if on)


def scene_defines(a: Appearance) -> tuple[str, ...]:
    """The scene pass's features for a look."""
    wet, snow = ("WET", a.wetness > 0.05), ("SNOW", a.snow > 0.0)
    lights = (("HEADLIGHTS", a.headlight > 0.0), ("STREETLIGHTS", a.streetlight > 0.0))
    return _switched_on((wet, snow, *lights))


def post_defines(a: Appearance) -> tuple[str, ...]:
    """The post pass's features for a look."""
    sun = a.sun_direction[2] > 0.0 and max(a.sun_rgb) > 0.0
    return _switched_on(
        (("FOG", a.fog_extinction_per_m > 0.0), ("RAIN", a.rain > 0.0), ("SUN", sun))
    )


def _span_uniform(spans: tuple[tuple[float, float], ...]) -> list[tuple[float, float]]:
    """Stretches as the shader's four (from, to) pairs: padded, infinities as +-1e9 m."""
    if len(spans) > MAX_SURFACE_SPANS:
        raise ValueError(f"at most {MAX_SURFACE_SPANS} stretches of one surface, got {len(spans)}")
    padding = [(0.0, 0.0)] * (MAX_SURFACE_SPANS - len(spans))
    return [(max(start, -1e9), min(end, 1e9)) for start, end in spans] + padding


def scene_uniforms(
    route: Route,
    s_m: float,
    lateral_offset_m: float,
    pose: CameraPose,
    layout: SceneLayout,
    a: Appearance,
    mount: CameraMount,
    aspect: float,
) -> dict[str, Any]:
    """The scene pass's uniforms: the camera, the light, the road's look and surfaces, the
    headlights and streetlights."""
    view_proj = projection_matrix(mount, aspect) @ view_matrix(pose)
    width = float(route.lane_width_at(s_m))
    aim, reach = HIGH_BEAM if a.headlight_high else LOW_BEAM
    head_direction = np.array(
        [
            math.cos(pose.yaw_rad) * math.cos(aim),
            math.sin(pose.yaw_rad) * math.cos(aim),
            math.sin(aim),
        ]
    )
    return {
        "u_view_proj": tuple(view_proj.T.ravel()),
        "u_camera": tuple(pose.position),
        "u_camera_route": (s_m + mount.forward_m, lateral_offset_m, pose.z_m),
        "u_sun_direction": a.sun_direction,
        "u_sun_rgb": a.sun_rgb,
        "u_ambient_rgb": a.ambient_rgb,
        "u_sky_zenith": a.sky_zenith_rgb,
        "u_sky_horizon": a.sky_horizon_rgb,
        "u_asphalt": a.asphalt_rgb,
        "u_verge": a.verge_rgb,
        "u_lane_width": width,
        "u_edge_lines": (float(-layout.lanes_right), float(1 + layout.lanes_left)),
        "u_seed": a.texture_seed,
        "u_wetness": a.wetness,
        "u_puddles": a.puddles,
        "u_snow": a.snow,
        "u_snow_spans": _span_uniform(a.snow_spans_m),
        "u_snow_span_count": len(a.snow_spans_m),
        "u_wet_spans": _span_uniform(a.wet_spans_m),
        "u_wet_span_count": len(a.wet_spans_m),
        "u_head_position": tuple(pose.position - np.array([0.0, 0.0, 0.9])),
        "u_head_direction": tuple(head_direction),
        "u_head": (a.headlight, reach),
        "u_street": (
            a.streetlight,
            a.streetlight_spacing_m,
            layout.lamp_offset_m(width),
            LAMP_HEIGHT_M,
        ),
        "u_street_rgb": a.streetlight_rgb,
        "u_tail": a.tail_lights,
    }


def post_uniforms(
    a: Appearance, pose: CameraPose, mount: CameraMount, size_px: tuple[int, int]
) -> dict[str, Any]:
    """The post pass's uniforms: the view rays, the sky, fog, rain and exposure."""
    width_px, height_px = size_px
    right, up, forward = pose.basis()
    tan_x = math.tan(math.radians(mount.fov_deg) / 2.0)
    return {
        "u_size": (float(width_px), float(height_px)),
        "u_right": tuple(right),
        "u_up": tuple(up),
        "u_forward": tuple(forward),
        "u_tan_half_fov": (tan_x, tan_x * height_px / width_px),
        "u_sky_zenith": a.sky_zenith_rgb,
        "u_sky_horizon": a.sky_horizon_rgb,
        "u_sun_direction": a.sun_direction,
        "u_sun_rgb": a.sun_rgb,
        "u_fog_rgb": a.fog_rgb,
        "u_fog": (a.fog_extinction_per_m, a.fog_start_m),
        "u_veil": 0.04 * a.headlight * float(a.night) * min(a.fog_extinction_per_m / 0.02, 1.0),
        "u_rain": a.rain,
        "u_seed": a.texture_seed,
        "u_exposure": a.exposure,
        "u_scene": 0,
    }
