"""Routes from OpenDRIVE with CARLA's parser reproduce the shipped route files."""

from __future__ import annotations

import platform
from importlib import resources

import numpy as np
import pytest

from vlm_case.sim.opendrive import (
    TOWN_LANES,
    gaussian_smooth,
    opendrive_samples,
    route_from_opendrive,
    shipped_opendrive,
)
from vlm_case.sim.route import TOWNS, RouteError, read_route_csv

if platform.system() != "Linux" or platform.machine() != "x86_64":  # carla wheels: Linux x86-64
    pytest.skip("the carla package ships wheels for Linux x86-64 only", allow_module_level=True)

# The CSVs store 4 decimals for positions, 6 for heading, 7 for curvature: agreement to their
# rounding is agreement.
TOLERANCE = {
    "s_m": 1e-9,
    "x_m": 6e-5,
    "y_m": 6e-5,
    "heading_rad": 6e-7,
    "curvature_1pm": 6e-8,
    "lane_width_m": 1e-9,
}


@pytest.mark.parametrize("town", sorted(TOWN_LANES))
def test_shipped_csv_is_reproduced_from_the_shipped_map(town: str) -> None:
    map_name, length, lanes = TOWN_LANES[town]
    built = opendrive_samples(shipped_opendrive(map_name), map_name, lanes, length)
    text = resources.files("vlm_case.sim").joinpath("data", TOWNS[town]).read_text()
    shipped = read_route_csv(TOWNS[town], text=text)
    for column, tolerance in TOLERANCE.items():
        difference = built[column] - shipped[column]
        if column == "heading_rad":
            difference = (difference + np.pi) % (2 * np.pi) - np.pi
        assert np.max(np.abs(difference)) < tolerance, column


def test_a_route_from_opendrive_is_a_valid_course() -> None:
    map_name, _, lanes = TOWN_LANES["town03"]
    route = route_from_opendrive(
        shipped_opendrive(map_name), lanes, 300.0, name="t03", map_name=map_name
    )
    assert route.length_m == pytest.approx(300.0)
    assert 1.0 / np.max(np.abs(route.curvature_1pm)) == pytest.approx(61.9, abs=0.2)


def test_bad_lane_sequences_and_maps_are_rejected() -> None:
    text = shipped_opendrive("Town03")
    with pytest.raises(RouteError, match="road 9999 lane 1 is not the start"):
        opendrive_samples(text, "Town03", [(9999, 1)], 100.0)
    with pytest.raises(RouteError, match="empty"):
        opendrive_samples(text, "Town03", [], 100.0)
    with pytest.raises(RouteError, match="no shipped OpenDRIVE map"):
        shipped_opendrive("Town99")


def test_gaussian_smoothing_keeps_constants_and_spreads_steps() -> None:
    assert np.allclose(gaussian_smooth(np.full(50, 2.0), 5.0), 2.0)
    step = gaussian_smooth(np.r_[np.zeros(50), np.ones(50)], 5.0)
    assert step[0] == pytest.approx(0.0)
    assert step[-1] == pytest.approx(1.0)
    assert step[49] == pytest.approx(0.5, abs=0.05)
    assert np.all(np.diff(step) >= -1e-15)
