"""The rendered frames: statistics move per label, the road lands where the route says,
frames are deterministic per seed, and bad requests are refused."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from vlm_case.context.labels import RoadSurface
from vlm_case.sim.camera.appearance import Appearance, appearance_for, with_surfaces
from vlm_case.sim.camera.mount import camera_pose, project_points
from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError
from vlm_case.sim.camera.scene import SceneLayout
from vlm_case.sim.camera.weather import (
    CLEAR_NIGHT,
    CLEAR_NOON,
    HARD_RAIN_NOON,
    HEAVY_FOG_NOON,
    CarlaConditions,
    VehicleLights,
)
from vlm_case.sim.route import load_route
from vlm_case.sim.surfaces import SurfaceProfile
from vlm_case.validation import InvalidInputError

ROUTE = load_route("town04")
S_M = 270.0  # on the first arc of the Town04 route
SEEDS = (1, 2, 3)
LUMA = np.array([0.2126, 0.7152, 0.0722])


def _appearance(conditions: CarlaConditions, seed: int, **changes: Any) -> Appearance:
    return dataclasses.replace(appearance_for(conditions, np.random.default_rng(seed)), **changes)


def _luma(renderer: Renderer, conditions: CarlaConditions, seed: int, **changes: Any) -> np.ndarray:
    frame = renderer.render(ROUTE, S_M, _appearance(conditions, seed, **changes), seed=seed)
    return np.asarray(frame.image.astype(float) @ LUMA)


def _road(luma: np.ndarray) -> np.ndarray:
    """The road just ahead: the bottom quarter, middle third."""
    h, w = luma.shape
    return luma[3 * h // 4 :, w // 3 : 2 * w // 3]


def _far_field(luma: np.ndarray) -> np.ndarray:
    """A band just below the horizon: road and roadside 50-300 m ahead."""
    h = luma.shape[0]
    return luma[int(0.39 * h) : int(0.53 * h)]


def _laplacian(luma: np.ndarray) -> np.ndarray:
    """Discrete Laplacian (zero on the border)."""
    result = np.zeros_like(luma)
    result[1:-1, 1:-1] = (
        4 * luma[1:-1, 1:-1] - luma[:-2, 1:-1] - luma[2:, 1:-1] - luma[1:-1, :-2] - luma[1:-1, 2:]
    )
    return result


@pytest.mark.parametrize("seed", SEEDS)
def test_fog_lowers_far_field_contrast(renderer: Renderer, seed: int) -> None:
    clear = _far_field(_luma(renderer, CLEAR_NOON, seed)).std()
    fog = _far_field(_luma(renderer, HEAVY_FOG_NOON, seed)).std()
    assert fog < 0.75 * clear


@pytest.mark.parametrize("seed", SEEDS)
def test_night_lowers_mean_luminance(renderer: Renderer, seed: int) -> None:
    assert (
        _luma(renderer, CLEAR_NIGHT, seed).mean() < 0.5 * _luma(renderer, CLEAR_NOON, seed).mean()
    )


@pytest.mark.parametrize("seed", SEEDS)
def test_snow_raises_road_brightness(renderer: Renderer, seed: int) -> None:
    snow = dataclasses.replace(CLEAR_NOON, snow=True)
    assert (
        _road(_luma(renderer, snow, seed)).mean()
        > 1.4 * _road(_luma(renderer, CLEAR_NOON, seed)).mean()
    )


def _highlight_spread(road: np.ndarray) -> float:
    return float(np.percentile(road, 99) - np.median(road))


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(
    "base",
    [CLEAR_NOON, dataclasses.replace(CLEAR_NIGHT, streetlights=True)],
    ids=["day", "night-lit"],
)
def test_wet_raises_specular_highlights(
    renderer: Renderer, seed: int, base: CarlaConditions
) -> None:
    wet = dataclasses.replace(base, wetness=90.0, precipitation_deposits=70.0)
    dry_spread = _highlight_spread(_road(_luma(renderer, base, seed)))
    wet_spread = _highlight_spread(_road(_luma(renderer, wet, seed)))
    assert wet_spread > 2.0 * dry_spread


@pytest.mark.parametrize("seed", SEEDS)
def test_rain_adds_high_frequency_streak_energy(renderer: Renderer, seed: int) -> None:
    # Measured over the sky that is smooth in the clear frame (the same pixels in both: the
    # scene does not move), so what rain adds there is its streaks and drops.
    rain = dataclasses.replace(CLEAR_NOON, precipitation=100.0)
    clear = _laplacian(_luma(renderer, CLEAR_NOON, seed, roadside_density=0.0))
    rainy = _laplacian(_luma(renderer, rain, seed, roadside_density=0.0))
    smooth_sky = np.abs(clear) < 6.0
    smooth_sky[int(0.35 * len(smooth_sky)) :] = False  # above the horizon only
    assert smooth_sky.sum() > 2000
    assert np.mean(rainy[smooth_sky] ** 2) > 3.0 * np.mean(clear[smooth_sky] ** 2) + 1.0


@pytest.mark.parametrize("seed", SEEDS)
def test_more_illumination_raises_road_luminance_at_night(renderer: Renderer, seed: int) -> None:
    none = _road(_luma(renderer, CLEAR_NIGHT, seed)).mean()
    partial_conditions = dataclasses.replace(CLEAR_NIGHT, vehicle_lights=VehicleLights.LOW)
    partial = _road(_luma(renderer, partial_conditions, seed)).mean()
    strong_conditions = dataclasses.replace(partial_conditions, streetlights=True)
    strong = _road(_luma(renderer, strong_conditions, seed)).mean()
    assert none < partial < strong
    assert strong > 3.0 * none


def test_a_marking_projected_from_the_route_lands_on_the_rendered_marking(
    renderer: Renderer,
) -> None:
    # With no lane to the right, the ego lane's right boundary is a solid edge line.
    layout = SceneLayout(lanes_left=1, lanes_right=0)
    steady = _appearance(CLEAR_NOON, 1, jitter_rad=(0.0, 0.0, 0.0), roadside_density=0.0)
    frame = renderer.render(ROUTE, S_M, steady, layout=layout, seed=1)
    luma = frame.image.astype(float) @ LUMA
    half = float(ROUTE.lane_width_at(S_M)) / 2.0
    s = S_M + np.linspace(6.0, 30.0, 13)
    x, y = ROUTE.position_at(s)
    heading = ROUTE.heading_at(s)
    points = np.c_[x + half * np.sin(heading), y - half * np.cos(heading), np.zeros_like(s)]
    u, v, ahead = project_points(points, frame.pose, frame.mount, 320, 180)
    assert ahead.all()
    rows, columns = np.round(v).astype(int), np.round(u).astype(int)
    inside = (rows >= 0) & (rows < 180) & (columns >= 4) & (columns < 316)
    assert inside.sum() >= 8
    on_line = luma[rows[inside], columns[inside]]
    beside = luma[rows[inside], columns[inside] + 4]  # asphalt, left of the line
    assert np.all(on_line > beside + 30.0), (on_line, beside)


def test_frames_are_deterministic_per_seed(renderer: Renderer) -> None:
    conditions = dataclasses.replace(CLEAR_NIGHT, streetlights=True, precipitation=100.0)
    first = renderer.render(ROUTE, S_M, _appearance(conditions, 5), lead_s_m=S_M + 30, seed=5)
    again = renderer.render(ROUTE, S_M, _appearance(conditions, 5), lead_s_m=S_M + 30, seed=5)
    other = renderer.render(ROUTE, S_M, _appearance(conditions, 6), lead_s_m=S_M + 30, seed=6)
    difference = np.abs(first.image.astype(int) - again.image.astype(int))
    assert difference.mean() < 0.5  # images compare with a tolerance, never by hash
    assert np.abs(first.image.astype(int) - other.image.astype(int)).mean() > 2.0


def test_the_camera_pose_follows_the_lane_pose() -> None:
    pose = camera_pose(ROUTE, S_M, lateral_offset_m=1.0, heading_error_rad=0.1)
    heading = float(ROUTE.heading_at(S_M))
    x, y = ROUTE.position_at(S_M)
    offset = np.array([pose.x_m - float(x), pose.y_m - float(y)])
    left = np.array([-np.sin(heading), np.cos(heading)])
    assert offset @ left == pytest.approx(1.0 + 1.0 * np.sin(0.1), abs=1e-9)
    assert pose.yaw_rad == pytest.approx(heading + 0.1)


def test_bad_requests_are_refused(renderer: Renderer) -> None:
    appearance = _appearance(CLEAR_NOON, 1)
    with pytest.raises(InvalidInputError, match="s_m"):
        renderer.render(ROUTE, ROUTE.end_s_m + 10.0, appearance)
    with pytest.raises(InvalidInputError, match="lateral_offset_m"):
        renderer.render(ROUTE, S_M, appearance, lateral_offset_m=float("nan"))
    with pytest.raises(InvalidInputError, match="width_px"):
        Renderer(8, 180)


def test_no_egl_context_gives_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import moderngl

    def refuse(**_: object) -> None:
        raise Exception("eglGetDisplay failed")  # what moderngl raises

    monkeypatch.setattr(moderngl, "create_standalone_context", refuse)
    with pytest.raises(RendererUnavailableError, match="libegl1"):
        Renderer(64, 36)


def test_reused_buffers_grow_and_give_the_same_frame_as_a_fresh_renderer(
    renderer: Renderer,
) -> None:
    appearance = _appearance(CLEAR_NOON, 3)
    fine = SceneLayout(step_m=0.25)  # several times the vertices the buffers start with
    grown = renderer.render(ROUTE, S_M, appearance, layout=fine, seed=3, lead_s_m=S_M + 20)
    after = renderer.render(ROUTE, S_M + 50, appearance, seed=3)
    with Renderer(320, 180) as fresh:
        expected_grown = fresh.render(
            ROUTE, S_M, appearance, layout=fine, seed=3, lead_s_m=S_M + 20
        )
    with Renderer(320, 180) as fresh:
        expected_after = fresh.render(ROUTE, S_M + 50, appearance, seed=3)
    for got, expected in ((grown, expected_grown), (after, expected_after)):
        assert np.abs(got.image.astype(int) - expected.image.astype(int)).mean() < 0.5


def _lane_centre_luma(
    renderer: Renderer, appearance: Appearance, ahead_m: np.ndarray
) -> np.ndarray:
    """The luminance of the ego lane's centre (a wheel track's inside) at distances ahead."""
    frame = renderer.render(ROUTE, S_M, appearance, seed=1)
    luma = frame.image.astype(float) @ LUMA
    s = S_M + ahead_m
    x, y = ROUTE.position_at(s)
    points = np.c_[x, y, np.zeros_like(s)]
    u, v, ahead = project_points(points, frame.pose, frame.mount, 320, 180)
    assert ahead.all()
    return np.asarray(luma[np.round(v).astype(int), np.round(u).astype(int)])


@pytest.mark.parametrize("seed", SEEDS)
def test_a_surface_change_ahead_is_drawn_where_it_begins(renderer: Renderer, seed: int) -> None:
    """Dry to snow 20 m ahead: the road is white past the change and as dry before it."""
    steady = _appearance(CLEAR_NOON, seed, jitter_rad=(0.0, 0.0, 0.0), roadside_density=0.0)
    change = SurfaceProfile((0.0, S_M + 20.0), (RoadSurface.DRY, RoadSurface.SNOW))
    shown = with_surfaces(steady, change, np.random.default_rng(seed))
    near, far = np.array([6.0, 8.0, 10.0]), np.array([28.0, 34.0, 40.0])
    dry_near = _lane_centre_luma(renderer, steady, near)
    dry_far = _lane_centre_luma(renderer, steady, far)
    assert np.allclose(_lane_centre_luma(renderer, shown, near), dry_near, atol=2.0)
    assert np.all(_lane_centre_luma(renderer, shown, far) > dry_far + 40.0)


def test_surfaces_of_one_kind_keep_the_conditions_look_and_others_are_removed() -> None:
    wet = appearance_for(HARD_RAIN_NOON, np.random.default_rng(1))
    to_dry = with_surfaces(
        wet,
        SurfaceProfile((0.0, 400.0), (RoadSurface.WET, RoadSurface.DRY)),
        np.random.default_rng(2),
    )
    assert to_dry.wetness == wet.wetness  # the wet stretch looks as the conditions say
    assert to_dry.wet_spans_m == ((-np.inf, 400.0),)
    assert (to_dry.snow, to_dry.snow_spans_m) == (0.0, ())
    many = SurfaceProfile(
        tuple(float(10 * i) for i in range(10)),
        tuple(RoadSurface.SNOW if i % 2 else RoadSurface.DRY for i in range(10)),
    )
    with pytest.raises(ValueError, match="at most 4"):
        with_surfaces(wet, many, np.random.default_rng(2))
