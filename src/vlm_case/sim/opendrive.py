"""Routes from any OpenDRIVE map, read with CARLA's own parser (the ``opendrive`` extra).

``carla.Map(name, xodr_text)`` parses an OpenDRIVE file offline, with no CARLA server. A
route is a sequence of (road id, lane id) pairs; starting where the first lane begins in its
driving direction, the lane centre is walked in small steps (``waypoint.next``), staying on
the listed lanes through junctions, then resampled at uniform arc length. Curvature is the
derivative of heading along the lane, smoothed with a Gaussian (OpenDRIVE maps from
RoadRunner are lines and arcs, so the exact curvature jumps where elements meet).

CARLA's world frame is left-handed; routes are stored in the right-handed OpenDRIVE frame:
``x = carla_x``, ``y = -carla_y``, ``heading = -radians(carla_yaw)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from importlib import resources
from typing import Any

import numpy as np

from vlm_case.sim.route import (
    DEFAULT_EXTENSION_M,
    DEFAULT_RUN_UP_M,
    FloatArray,
    Route,
    RouteError,
    route_from_samples,
)

WALK_STEP_M = 0.25
SPACING_M = 0.5
SMOOTHING_SIGMA_M = 2.5

TOWN_LANES: dict[str, tuple[str, float, tuple[tuple[int, int], ...]]] = {
    "town03": ("Town03", 350.0, ((76, 3), (723, 3), (75, 3))),
    "town04": ("Town04", 1000.0, ((6, -4), (45, -4), (103, -4), (46, -4), (659, 4), (47, -4))),
}
"""The shipped routes as (map, length, lane sequence): what ``town03_route.csv`` and
``town04_route.csv`` were sampled from."""


def parse_lane_sequence(text: str) -> list[tuple[int, int]]:
    """``"76:3,723:3"`` as [(76, 3), (723, 3)]: the lanes in driving order.

    Raises:
        ValueError: an item is not ROAD:LANE with two integers (the message quotes the text).
    """
    try:
        pairs = [item.split(":") for item in text.split(",") if item.strip()]
        return [(int(road), int(lane)) for road, lane in pairs]
    except ValueError:
        raise ValueError(
            f"{text!r}: expected ROAD:LANE pairs separated by commas, e.g. 76:3,723:3"
        ) from None


def _carla() -> Any:
    try:
        import carla
    except ImportError:
        raise RouteError(
            "building routes from OpenDRIVE needs CARLA's parser: pip install 'vlm-case[opendrive]'"
        ) from None
    return carla


def shipped_opendrive(map_name: str) -> str:
    """The text of a shipped OpenDRIVE map (``"Town03"`` or ``"Town04"``)."""
    path = resources.files("vlm_case.sim").joinpath("data", "opendrive", f"{map_name}.xodr")
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RouteError(f"no shipped OpenDRIVE map {map_name!r}") from None


def _pose(waypoint: Any) -> tuple[float, float, float]:
    location = waypoint.transform.location
    return location.x, -location.y, -math.radians(waypoint.transform.rotation.yaw)


def _start_waypoint(world_map: Any, road_id: int, lane_id: int) -> Any:
    for entry, _ in world_map.get_topology():
        if entry.road_id == road_id and entry.lane_id == lane_id and not entry.is_junction:
            return entry
    raise RouteError(f"road {road_id} lane {lane_id} is not the start of a driving lane")


def _walk(world_map: Any, lanes: Sequence[tuple[int, int]], length_m: float) -> list[Any]:
    """Waypoints every ``WALK_STEP_M`` along the lane sequence, a little past ``length_m``."""
    current = _start_waypoint(world_map, *lanes[0])
    waypoints, index, travelled = [current], 0, 0.0
    last_x, last_y, _ = _pose(current)
    while travelled < length_m + 2.0:
        candidates = current.next(WALK_STEP_M)
        chosen = None
        for position in (index, index + 1):
            if position < len(lanes):
                chosen = next(
                    (c for c in candidates if (c.road_id, c.lane_id) == tuple(lanes[position])),
                    None,
                )
                if chosen is not None:
                    index = position
                    break
        if chosen is None:  # a lane id may change between sections of one road
            chosen = next((c for c in candidates if c.road_id == lanes[index][0]), None)
        if chosen is None:
            road, lane = lanes[index]
            raise RouteError(f"the lane sequence breaks after road {road} lane {lane}")
        x, y, _ = _pose(chosen)
        travelled += math.hypot(x - last_x, y - last_y)
        last_x, last_y, current = x, y, chosen
        waypoints.append(current)
    return waypoints


def gaussian_smooth(values: FloatArray, sigma_samples: float) -> FloatArray:
    """Gaussian smoothing with edge values repeated (kernel truncated at 4 sigma)."""
    radius = int(4.0 * sigma_samples + 0.5)
    offsets = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (offsets / sigma_samples) ** 2)
    kernel /= kernel.sum()
    padded = np.concatenate([np.full(radius, values[0]), values, np.full(radius, values[-1])])
    return np.convolve(padded, kernel, mode="valid")


def opendrive_samples(
    xodr_text: str, map_name: str, lanes: Sequence[tuple[int, int]], length_m: float
) -> dict[str, FloatArray]:
    """Route samples every 0.5 m along a lane sequence of an OpenDRIVE map."""
    if not lanes:
        raise RouteError("the lane sequence is empty")
    if not length_m > 0.0:
        raise RouteError(f"length_m: must be > 0, got {length_m!r}")
    carla = _carla()
    try:
        world_map = carla.Map(map_name, xodr_text)
    except RuntimeError as error:
        raise RouteError(
            f"{map_name}: CARLA could not parse the OpenDRIVE text ({error})"
        ) from None
    waypoints = _walk(world_map, lanes, length_m)
    x, y, heading = (
        np.asarray(column) for column in zip(*(_pose(w) for w in waypoints), strict=True)
    )
    width = np.asarray([w.lane_width for w in waypoints])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    keep = np.concatenate([[True], np.diff(arc) > 1e-9])
    x, y, heading, width, arc = x[keep], y[keep], np.unwrap(heading[keep]), width[keep], arc[keep]
    s = np.arange(0.0, length_m + 1e-9, SPACING_M)
    heading_s = np.interp(s, arc, heading)
    curvature = gaussian_smooth(np.gradient(heading_s, s), SMOOTHING_SIGMA_M / SPACING_M)
    return {
        "s_m": s,
        "x_m": np.interp(s, arc, x),
        "y_m": np.interp(s, arc, y),
        "heading_rad": heading_s,
        "curvature_1pm": curvature,
        "lane_width_m": np.interp(s, arc, width),
    }


def route_from_opendrive(
    xodr_text: str,
    lanes: Sequence[tuple[int, int]],
    length_m: float,
    *,
    name: str = "opendrive",
    map_name: str = "map",
    run_up_m: float = DEFAULT_RUN_UP_M,
    extension_m: float = DEFAULT_EXTENSION_M,
) -> Route:
    """A course (run-up, route, extension) along a lane sequence of any OpenDRIVE map.

    Args:
        xodr_text: the OpenDRIVE file's text.
        lanes: (road id, lane id) pairs in driving order, junction connectors included.
        length_m: route length to sample.
        name: the route's name.
        map_name: the map's name for CARLA's parser.
        run_up_m: straight run-up before the route.
        extension_m: straight extension after it.
    """
    samples = opendrive_samples(xodr_text, map_name, lanes, length_m)
    return route_from_samples(name, samples, run_up_m=run_up_m, extension_m=extension_m)
