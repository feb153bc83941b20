"""Routes: the shipped CARLA geometry, the lane-frame projection, bad route data."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vlm_case.sim.route import (
    RouteError,
    load_route,
    load_route_csv,
    read_route_csv,
    route_from_samples,
)

TOWN03 = load_route("town03")
TOWN04 = load_route("town04")


def test_shipped_routes_have_the_documented_geometry() -> None:
    assert TOWN03.length_m == pytest.approx(350.0)
    assert TOWN04.length_m == pytest.approx(1000.0)
    assert 1.0 / np.max(np.abs(TOWN03.curvature_1pm)) == pytest.approx(61.9, abs=0.1)
    assert 1.0 / np.max(np.abs(TOWN04.curvature_1pm)) == pytest.approx(195.5, abs=0.1)
    for route in (TOWN03, TOWN04):
        assert route.route_start_s_m == pytest.approx(150.0)
        assert np.all(route.lane_width_m == 3.5)
        # The run-up is straight and ends exactly at the mapped route's first sample.
        assert np.all(route.curvature_1pm[route.s_m < route.route_start_s_m] == 0.0)


def test_town04_first_arc_begins_62_m_into_the_route() -> None:
    s = TOWN04.s_m - TOWN04.route_start_s_m
    on_arc = (s > 60.0) & (np.abs(TOWN04.curvature_1pm - 1 / 195.5) < 1e-4)
    assert 62.0 < float(s[on_arc].min()) < 70.0


@given(st.floats(0.0, 1740.0), st.floats(-1.7, 1.7), st.floats(-0.4, 0.4))
def test_projection_inverts_the_lane_frame(s_m: float, offset_m: float, yaw_error: float) -> None:
    heading = float(TOWN04.heading_at(s_m))
    x, y = TOWN04.position_at(s_m)
    px, py = float(x) - offset_m * math.sin(heading), float(y) + offset_m * math.cos(heading)
    pose = TOWN04.project(px, py, heading + yaw_error, s_hint_m=s_m + 4.0)
    assert pose.s_m == pytest.approx(s_m, abs=1e-6)
    assert pose.lateral_offset_m == pytest.approx(offset_m, abs=1e-6)
    assert pose.heading_error_rad == pytest.approx(yaw_error, abs=1e-9)


def test_projection_is_exact_on_an_arc() -> None:
    # A synthetic arc of radius 60 m: the projection must match circle geometry exactly.
    s = np.arange(0.0, 100.0 + 1e-9, 0.5)
    k = 1.0 / 60.0
    samples = {
        "s_m": s,
        "x_m": np.sin(k * s) / k,
        "y_m": (1.0 - np.cos(k * s)) / k,
        "heading_rad": k * s,
        "curvature_1pm": np.full_like(s, k),
        "lane_width_m": np.full_like(s, 3.5),
    }
    route = route_from_samples("arc", samples, run_up_m=0.0, extension_m=0.0)
    # A point 1 m left of the arc (toward the centre) at arc length 33.3 m.
    angle = k * 33.3
    radius = 60.0 - 1.0
    pose = route.project(radius * math.sin(angle), 60.0 - radius * math.cos(angle), angle)
    assert pose.s_m == pytest.approx(33.3, abs=1e-9)
    assert pose.lateral_offset_m == pytest.approx(1.0, abs=1e-9)


def test_left_of_the_lane_is_positive() -> None:
    s = TOWN04.route_start_s_m - 50.0  # the run-up heads south (heading about -pi/2)
    x, y = TOWN04.position_at(s)
    heading = float(TOWN04.heading_at(s))
    left_x, left_y = float(x) - math.sin(heading), float(y) + math.cos(heading)
    assert TOWN04.project(left_x, left_y, heading).lateral_offset_m == pytest.approx(1.0)


def test_curvature_preview_sees_the_curve_ahead() -> None:
    start = TOWN04.route_start_s_m
    assert TOWN04.max_abs_curvature_ahead(start, 30.0) < 1 / 400
    assert TOWN04.max_abs_curvature_ahead(start, 100.0) == pytest.approx(1 / 195.5, rel=1e-3)


def _samples() -> dict[str, np.ndarray]:
    s = np.arange(0.0, 20.0, 0.5)
    return {
        "s_m": s,
        "x_m": s.copy(),
        "y_m": np.zeros_like(s),
        "heading_rad": np.zeros_like(s),
        "curvature_1pm": np.zeros_like(s),
        "lane_width_m": np.full_like(s, 3.5),
    }


@pytest.mark.parametrize(
    ("column", "index", "value", "message"),
    [
        ("x_m", 10, math.nan, "NaN"),
        ("x_m", 10, 50.0, "gap or jump"),
        ("s_m", 5, 2.6, "uniform"),
        ("heading_rad", 7, 1.0, "heading disagrees"),
        ("lane_width_m", 3, 0.0, "lane_width_m must be > 0"),
        # An absurd curvature on one row used to pass and made the MPC solve hang.
        ("curvature_1pm", 12, 1e6, r"curvature 1e\+06 1/m at s = 6\.00 m is beyond any road"),
        # Plausible in size, but the arc it implies misses the next sample.
        ("curvature_1pm", 12, 0.1, "disagrees with the positions"),
    ],
)
def test_bad_routes_are_rejected(column: str, index: int, value: float, message: str) -> None:
    samples = _samples()
    samples[column][index] = value
    with pytest.raises(RouteError, match=message):
        route_from_samples("bad", samples, run_up_m=0.0, extension_m=0.0)


def test_bad_route_files_and_towns_are_rejected() -> None:
    with pytest.raises(RouteError, match="header"):
        read_route_csv("x.csv", text="a,b,c\n1,2,3\n")
    with pytest.raises(RouteError, match="not a number"):
        read_route_csv(
            "x.csv", text="s_m,x_m,y_m,heading_rad,curvature_1pm,lane_width_m\n0,1,x,0,0,3\n"
        )
    with pytest.raises(RouteError, match="unknown town 'town99'"):
        load_route("town99")


def test_a_route_file_that_is_not_text_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.csv"
    path.write_bytes(b"\xff\xfe\x00 not utf-8")
    with pytest.raises(RouteError, match=r"binary\.csv: not a UTF-8 text file"):
        load_route_csv(path)
