"""What each frame of a dataset shows: a pure function of (number of frames, seed).

Frame i draws, from ``default_rng([seed, i])``: a town (Town03 or Town04, even odds), a pose
on its route (arc length anywhere on the route, lateral offset ~ N(0, 0.25 m) within
+-0.8 m, heading error ~ N(0, 0.02 rad)), a lead vehicle half of the time (bumper gap
6-80 m), and CARLA-style conditions that carry the frame's labels
(:func:`~vlm_case.sim.camera.appearance.sample_conditions`). The labels and split come from
the stratified allocation of :mod:`.grid`, shuffled so that any prefix of the plan covers the
strata evenly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from vlm_case.context.labels import SceneContext
from vlm_case.dataset.grid import Split, assign_splits
from vlm_case.sim.camera.appearance import sample_conditions
from vlm_case.sim.camera.weather import CarlaConditions
from vlm_case.sim.route import Route, load_route
from vlm_case.validation import InvalidInputError

TOWNS = ("town03", "town04")


@dataclass(frozen=True, slots=True)
class FramePlan:
    """One frame of the dataset."""

    index: int
    context: SceneContext
    split: Split
    town: str
    s_m: float
    lateral_offset_m: float
    heading_error_rad: float
    lead_gap_m: float | None
    seed: int
    conditions: CarlaConditions

    @property
    def image_name(self) -> str:
        """The image's path inside the dataset folder."""
        return f"images/{self.index:06d}.png"


@cache
def town_route(town: str) -> Route:
    """The town's route (loaded once per process)."""
    return load_route(town)


def plan_dataset(
    n_frames: int, seed: int, route_span: tuple[float, float] = (0.0, 1.0)
) -> list[FramePlan]:
    """Every frame of an ``n_frames`` dataset for ``seed`` (see module docstring).

    Args:
        n_frames: how many frames.
        seed: draws everything.
        route_span: the share of each route the frames are taken from (``(0.7, 1.0)``: its
            last 30 %), so that a model can be tested on stretches it never saw.

    Raises:
        InvalidInputError: a span outside [0, 1] or empty.
    """
    low, high = route_span
    if not 0.0 <= low < high <= 1.0:
        raise InvalidInputError(f"route_span: expected 0 <= start < end <= 1, got {route_span}")
    allocation = assign_splits(n_frames)
    order = np.random.default_rng([seed, 0x5EED]).permutation(len(allocation))
    frames = []
    for index, slot in enumerate(order):
        context, split = allocation[int(slot)]
        rng = np.random.default_rng([seed, index])
        town = TOWNS[int(rng.integers(len(TOWNS)))]
        route = town_route(town)
        s_m = float(
            rng.uniform(
                route.route_start_s_m + low * route.length_m,
                route.route_start_s_m + high * route.length_m,
            )
        )
        offset = float(np.clip(rng.normal(0.0, 0.25), -0.8, 0.8))
        heading = float(rng.normal(0.0, 0.02))
        gap = float(rng.uniform(6.0, 80.0)) if rng.random() < 0.5 else None
        frame_seed = int(rng.integers(2**31))
        conditions = sample_conditions(context, rng)
        frames.append(
            FramePlan(
                index, context, split, town, s_m, offset, heading, gap, frame_seed, conditions
            )
        )
    return frames
