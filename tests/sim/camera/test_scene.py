"""The frame geometry: a roadside that does not depend on where the camera is."""

from __future__ import annotations

import numpy as np

from vlm_case.sim.camera.scene import CELL_M, TOWN_LAYOUTS, build_scene, roadside_boxes
from vlm_case.sim.route import load_route

ROUTE = load_route("town04")
LAYOUT = TOWN_LAYOUTS["town04"]


def _cells(boxes: np.ndarray, first: float, last: float) -> np.ndarray:
    s = boxes[:, 11]
    inside = boxes[(s >= first) & (s < last)]
    return inside[np.lexsort(inside.T[::-1])]


def test_the_roadside_is_the_same_from_any_camera_position() -> None:
    near = roadside_boxes(
        ROUTE, 200.0, 400.0, 3.5, LAYOUT, seed=9, density=0.8, streetlight_spacing_m=35.0
    )
    far = roadside_boxes(
        ROUTE, 300.0, 600.0, 3.5, LAYOUT, seed=9, density=0.8, streetlight_spacing_m=35.0
    )
    # Cells fully inside both windows hold the same objects.
    first, last = 300.0 + CELL_M, 400.0 - CELL_M
    assert np.array_equal(_cells(near, first, last), _cells(far, first, last))
    other_seed = roadside_boxes(
        ROUTE, 200.0, 400.0, 3.5, LAYOUT, seed=10, density=0.8, streetlight_spacing_m=35.0
    )
    assert not np.array_equal(_cells(near, first, last), _cells(other_seed, first, last))


def test_objects_stay_off_the_road_and_the_lead_sits_in_the_lane() -> None:
    scene = build_scene(
        ROUTE, 300.0, LAYOUT, seed=1, density=1.0, streetlight_spacing_m=30.0, lead_s_m=340.0
    )
    right, left = LAYOUT.road_edges_m(float(ROUTE.lane_width_at(300.0)))
    d, half_width = scene.boxes[:, 12], scene.boxes[:, 4] / 2
    lead = np.isclose(scene.boxes[:, 11], 340.0, atol=3.0) & (np.abs(d) < 1.5)
    assert lead.sum() >= 2  # body and cabin (wheels and tail lights sit around them)
    # Everything standing on the ground beside the road stays off the pavement (only the
    # streetlight arms and heads, 8 m up, reach over it).
    bottom = scene.boxes[:, 2] - scene.boxes[:, 5] / 2
    standing = ~lead & (bottom < 1.0) & (np.abs(d) > 1.5)
    off_road = (d[standing] - half_width[standing] >= left - 1e-6) | (
        d[standing] + half_width[standing] <= right + 1e-6
    )
    assert standing.sum() > 20
    assert off_road.all()
    assert len(scene.ribbon_indices) % 3 == 0
    assert scene.ribbon_indices.max() < len(scene.ribbon_vertices)
