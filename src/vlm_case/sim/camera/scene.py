"""The geometry around the ego for one frame, built from the route (pure NumPy).

* Ribbons along the route: the paved road (ego lane, the lanes beside it, shoulders) and the
  verges out to 40 m; each vertex carries its route coordinates (s, d) so the shaders draw
  markings, snow ruts and streetlight pools in the road's own frame.
* A terrain plane under everything, out to the horizon.
* Boxes (instanced): trees, poles, streetlights, guard rails, the lead vehicle. Roadside
  objects are placed per 10 m cell of the route from ``(seed, cell)``, so every frame of one
  seed shows the same roadside, wherever the camera is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vlm_case.sim.lead import LeadSpec
from vlm_case.sim.route import Route
from vlm_case.validation import non_negative, positive, settings
from vlm_case.vehicle.config import VehicleConfig

FloatArray = NDArray[np.float32]

ROAD, VERGE, OBJECT = 0.0, 1.0, 2.0
"""Surface kinds (a vertex attribute)."""

GLOW_LAMP, GLOW_TAIL = 1.0, 2.0
"""Emissive kinds of boxes: a streetlight's head, a tail light."""

INSTANCE_FLOATS = 13
"""Per box: centre (3), size (3), yaw, colour (3), emissive kind, route s and d."""

CELL_M = 10.0
LAMP_HEIGHT_M = 7.9
LAMP_REACH_M = 1.8
"""A streetlight's head hangs this far from its pole, toward the road."""
LAMP_SETBACK_M = 1.0
"""Streetlight poles stand this far outside the road's right edge."""


@settings
class SceneLayout:
    """The road as drawn around the route's lane (the ego's).

    Attributes:
        lanes_left, lanes_right: lanes beside the ego's.
        shoulder_m: paved strip beyond the outer edge lines.
        verge_m: how far the verges reach from the road.
        ahead_m, behind_m: road drawn ahead of and behind the camera.
        step_m: ribbon resolution along the route.
        barriers: guard rails along both road edges (highway).
    """

    lanes_left: int = non_negative(1)
    lanes_right: int = non_negative(1)
    shoulder_m: float = non_negative(1.0)
    verge_m: float = positive(40.0)
    ahead_m: float = positive(320.0)
    behind_m: float = non_negative(15.0)
    step_m: float = positive(2.0)
    barriers: bool = False

    def road_edges_m(self, lane_width_m: float) -> tuple[float, float]:
        """Lateral offsets of the paved road's right and left edges from the ego lane centre."""
        right = -(self.lanes_right + 0.5) * lane_width_m - self.shoulder_m
        left = (self.lanes_left + 0.5) * lane_width_m + self.shoulder_m
        return right, left

    def lamp_offset_m(self, lane_width_m: float) -> float:
        """Lateral offset of the streetlight heads (the shader lights the road from there)."""
        return self.road_edges_m(lane_width_m)[0] - LAMP_SETBACK_M + LAMP_REACH_M


TOWN_LAYOUTS: dict[str, SceneLayout] = {
    "town03": SceneLayout(lanes_left=1, lanes_right=0, shoulder_m=1.5),
    "town04": SceneLayout(lanes_left=2, lanes_right=1, shoulder_m=2.5, barriers=True),
}
"""Roads as the two towns' routes have them (Town03 urban, Town04 a four-lane highway)."""


@dataclass(frozen=True)
class SceneGeometry:
    """Vertex data for one frame."""

    ribbon_vertices: FloatArray  # (n, 6): x, y, z, s, d, kind
    ribbon_indices: NDArray[np.uint32]
    boxes: FloatArray  # (m, INSTANCE_FLOATS)


def _ribbon(
    centre: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    d_from: float,
    d_to: float,
    z_m: float,
    kind: float,
) -> tuple[np.ndarray, np.ndarray]:
    """A strip between two lateral offsets; ``centre`` is (s, x, y, heading) of the samples."""
    s, x, y, heading = centre
    nx, ny = -np.sin(heading), np.cos(heading)
    columns = []
    for d in (d_from, d_to):
        column = np.empty((len(s), 6))
        column[:, 0] = x + d * nx
        column[:, 1] = y + d * ny
        column[:, 2] = z_m
        column[:, 3] = s
        column[:, 4] = d
        column[:, 5] = kind
        columns.append(column)
    vertices = np.stack(columns, axis=1).reshape(-1, 6)  # row i: (inner_i, outer_i)
    n = len(s)
    i = np.arange(n - 1, dtype=np.uint32) * 2
    quads = np.stack([i, i + 1, i + 2, i + 1, i + 3, i + 2], axis=1).ravel()
    return vertices, quads


def _uniforms(seed: int, cells: np.ndarray, slots: int) -> np.ndarray:
    """(cells, slots) uniform numbers in [0, 1), a pure function of (seed, cell, slot).

    Counter-based (SplitMix64 of the three), so a cell's objects do not depend on which
    other cells a frame draws.
    """
    with np.errstate(over="ignore"):
        key = (
            np.uint64(seed & 0xFFFFFFFF) * np.uint64(0x9E3779B97F4A7C15)
            + cells.astype(np.int64).astype(np.uint64)[:, None] * np.uint64(0xBF58476D1CE4E5B9)
            + np.arange(slots, dtype=np.uint64)[None, :] * np.uint64(0x94D049BB133111EB)
        )
        z = key + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return np.asarray((z >> np.uint64(11)).astype(np.float64) / float(1 << 53))


def _boxes(
    s_m: np.ndarray,
    d_m: np.ndarray,
    z_m: np.ndarray | float,
    size: np.ndarray | tuple[float, float, float],
    rgb: np.ndarray | tuple[float, float, float],
    glow: float = 0.0,
) -> np.ndarray:
    """Boxes at road coordinates (s, d), as rows of INSTANCE_FLOATS (placed by _place)."""
    s_m = np.asarray(s_m, dtype=np.float64)
    rows = np.zeros((len(s_m), INSTANCE_FLOATS))
    rows[:, 2] = z_m
    rows[:, 3:6] = size
    rows[:, 7:10] = rgb
    rows[:, 10] = glow
    rows[:, 11] = s_m
    rows[:, 12] = d_m
    return rows


def _place(route: Route, parts: list[np.ndarray]) -> np.ndarray:
    """World position and yaw of every box, aligned with the road at its (s, d)."""
    rows = np.concatenate(parts)
    s_m, d_m = rows[:, 11], rows[:, 12]
    x, y = route.position_at(s_m)
    heading = route.heading_at(s_m)
    rows[:, 0] = x - d_m * np.sin(heading)
    rows[:, 1] = y + d_m * np.cos(heading)
    rows[:, 6] = heading
    return rows


def roadside_boxes(
    route: Route,
    s_from_m: float,
    s_to_m: float,
    lane_width_m: float,
    layout: SceneLayout,
    seed: int,
    density: float,
    streetlight_spacing_m: float,
) -> np.ndarray:
    """Trees, poles, streetlight posts and guard rails between two arc lengths."""
    right_edge, left_edge = layout.road_edges_m(lane_width_m)
    cells = np.arange(math.floor(s_from_m / CELL_M), math.ceil(s_to_m / CELL_M))
    u = _uniforms(seed, cells, 16)
    base = cells * CELL_M
    parts = []
    for side, edge, k in ((-1.0, right_edge, 0), (1.0, left_edge, 8)):
        tree = u[:, k] < 0.6 * density
        s = base[tree] + CELL_M * u[tree, k + 1]
        d = edge + side * (4.0 + 26.0 * u[tree, k + 2])
        height = 2.0 + 2.0 * u[tree, k + 3]
        crown = 2.5 + 2.5 * u[tree, k + 4]
        trunk_size = np.c_[np.full_like(s, 0.4), np.full_like(s, 0.4), height]
        parts.append(_boxes(s, d, height / 2, trunk_size, (0.12, 0.08, 0.05)))
        green = np.c_[np.full_like(s, 0.04), 0.08 + 0.08 * u[tree, k + 5], np.full_like(s, 0.03)]
        crown_size = np.c_[crown, crown, 1.2 * crown]
        parts.append(_boxes(s, d, height + 0.6 * crown, crown_size, green))
        pole = u[:, k + 6] < 0.12 * density
        s = base[pole] + CELL_M * u[pole, k + 7]
        d = np.full_like(s, edge + side * 2.0)
        parts.append(_boxes(s, d, 2.5, (0.15, 0.15, 5.0), (0.35, 0.35, 0.33)))
    if layout.barriers:
        centres = base + CELL_M / 2
        for edge, side in ((right_edge, -1.0), (left_edge, 1.0)):
            d = np.full_like(centres, edge + side * 0.4)
            parts.append(_boxes(centres, d, 0.6, (CELL_M, 0.12, 0.35), (0.45, 0.46, 0.47)))
    # Streetlights on the right at a fixed spacing (their pools are drawn by the shader).
    posts = (
        np.arange(
            math.floor(s_from_m / streetlight_spacing_m),
            math.ceil(s_to_m / streetlight_spacing_m) + 1,
        )
        * streetlight_spacing_m
    )
    post = right_edge - LAMP_SETBACK_M
    grey = (0.3, 0.3, 0.3)
    parts.append(_boxes(posts, np.full_like(posts, post), 4.0, (0.22, 0.22, 8.0), grey))
    arm = np.full_like(posts, post + LAMP_REACH_M / 2)
    parts.append(_boxes(posts, arm, 8.1, (0.12, LAMP_REACH_M, 0.12), grey))
    head = np.full_like(posts, post + LAMP_REACH_M)
    lamp = (0.7, 0.35, 0.18)
    parts.append(_boxes(posts, head, LAMP_HEIGHT_M, lamp, (0.9, 0.9, 0.85), GLOW_LAMP))
    return _place(route, parts)


def lead_boxes(route: Route, s_m: float, d_m: float, rgb: tuple[float, float, float]) -> np.ndarray:
    """A car body, cabin, wheels and two tail lights centred at (s, d)."""
    one = np.array([s_m])
    dark = (0.02, 0.02, 0.02)
    parts = [
        _boxes(one, np.array([d_m]), 0.75, (4.6, 1.9, 0.85), rgb),
        _boxes(one - 0.3, np.array([d_m]), 1.45, (2.5, 1.7, 0.6), (0.05, 0.06, 0.07)),
    ]
    wheels_s = s_m + np.array([-1.45, -1.45, 1.45, 1.45])
    wheels_d = d_m + np.array([-0.8, 0.8, -0.8, 0.8])
    parts.append(_boxes(wheels_s, wheels_d, 0.35, (0.7, 0.3, 0.7), dark))
    tails_d = d_m + np.array([-0.65, 0.65])
    red = (0.9, 0.05, 0.03)
    parts.append(_boxes(np.full(2, s_m - 2.31), tails_d, 0.95, (0.04, 0.35, 0.15), red, GLOW_TAIL))
    return _place(route, parts)


def lead_centre_s_m(
    ego_s_m: float,
    gap_m: float,
    ego_length_m: float = VehicleConfig().length_m,
    lead_length_m: float = LeadSpec().length_m,
) -> float:
    """Arc length of the lead's centre for a bumper-to-bumper ``gap_m`` (as the loop counts it)."""
    return ego_s_m + 0.5 * ego_length_m + gap_m + 0.5 * lead_length_m


def build_scene(
    route: Route,
    camera_s_m: float,
    layout: SceneLayout,
    seed: int,
    density: float,
    streetlight_spacing_m: float,
    lead_s_m: float | None = None,
    lead_rgb: tuple[float, float, float] = (0.6, 0.1, 0.1),
) -> SceneGeometry:
    """All geometry of one frame (see module docstring)."""
    s_from = max(camera_s_m - layout.behind_m, float(route.s_m[0]))
    s_to = min(camera_s_m + layout.ahead_m, route.end_s_m)
    count = max(math.ceil((s_to - s_from) / layout.step_m) + 1, 2)
    s = np.linspace(s_from, s_to, count)
    x, y = route.position_at(s)
    centre = (s, x, y, route.heading_at(s))
    width = float(route.lane_width_at(camera_s_m))
    right, left = layout.road_edges_m(width)
    parts = [
        _ribbon(centre, right, left, 0.0, ROAD),
        _ribbon(centre, left, left + layout.verge_m, -0.02, VERGE),
        _ribbon(centre, right - layout.verge_m, right, -0.02, VERGE),
    ]
    # The terrain: a square around the camera, below the ribbons.
    cx, cy = route.position_at(camera_s_m)
    half = 3000.0
    corners = np.array(
        [
            [cx - half, cy - half],
            [cx + half, cy - half],
            [cx - half, cy + half],
            [cx + half, cy + half],
        ]
    )
    terrain = np.c_[corners, np.full(4, -0.3), np.zeros(4), np.full(4, 1e4), np.full(4, VERGE)]
    parts.append((terrain, np.array([0, 1, 2, 1, 3, 2], dtype=np.uint32)))
    vertices, indices, offset = [], [], 0
    for part_vertices, part_indices in parts:
        vertices.append(part_vertices)
        indices.append(part_indices + offset)
        offset += len(part_vertices)
    boxes = roadside_boxes(route, s_from, s_to, width, layout, seed, density, streetlight_spacing_m)
    if lead_s_m is not None and s_from <= lead_s_m <= s_to:
        boxes = np.concatenate([boxes, lead_boxes(route, lead_s_m, 0.0, lead_rgb)])
    return SceneGeometry(
        ribbon_vertices=np.concatenate(vertices).astype(np.float32),
        ribbon_indices=np.concatenate(indices).astype(np.uint32),
        boxes=boxes.astype(np.float32),
    )
