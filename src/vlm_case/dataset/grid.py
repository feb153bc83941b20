"""The label grid of the dataset and its stratified split.

The grid holds every joint label the camera can show consistently: by day the prompt's
tie-break makes illumination ``none``, and heavy rain wets the road, so (dry, heavy rain) is
left out. That leaves 32 strata; 10,560 frames give 330 per stratum, split 264 / 33 / 33,
which is the paper's 8,448 / 1,056 / 1,056.
"""

from __future__ import annotations

import enum

import numpy as np

from vlm_case.context.labels import (
    ALL_CONTEXTS,
    IlluminationAssistance,
    RoadSurface,
    SceneContext,
    TimeOfDay,
    Weather,
)
from vlm_case.validation import InvalidInputError


class Split(enum.StrEnum):
    """The three parts of the dataset."""

    TRAIN = "train"
    VALIDATION = "val"
    TEST = "test"


SPLIT_SHARES: dict[Split, float] = {Split.TRAIN: 0.8, Split.VALIDATION: 0.1, Split.TEST: 0.1}


def _consistent(context: SceneContext) -> bool:
    day = context.time_of_day is TimeOfDay.DAY
    if day and context.illumination_assistance is not IlluminationAssistance.NONE:
        return False
    return not (context.road_surface is RoadSurface.DRY and context.weather is Weather.HEAVY_RAIN)


LABEL_GRID: tuple[SceneContext, ...] = tuple(filter(_consistent, ALL_CONTEXTS))
"""The 32 joint labels, in a fixed order."""


def largest_remainder(total: int, shares: np.ndarray) -> np.ndarray:
    """Integers proportional to ``shares`` that sum to ``total`` (Hamilton's method)."""
    quotas = total * shares / shares.sum()
    counts = np.floor(quotas).astype(int)
    order = np.argsort(-(quotas - counts), kind="stable")
    counts[order[: total - counts.sum()]] += 1
    return np.asarray(counts, dtype=int)


def stratum_counts(n_frames: int) -> np.ndarray:
    """Frames per stratum of :data:`LABEL_GRID` (as equal as possible)."""
    if n_frames < 1:
        raise InvalidInputError(f"n: must be >= 1, got {n_frames}")
    return largest_remainder(n_frames, np.ones(len(LABEL_GRID)))


def split_counts(n_frames: int) -> dict[Split, int]:
    """Frames per split over the whole dataset (80 / 10 / 10 by largest remainder)."""
    shares = np.array(list(SPLIT_SHARES.values()))
    return dict(
        zip(SPLIT_SHARES, (int(c) for c in largest_remainder(n_frames, shares)), strict=True)
    )


def assign_splits(n_frames: int) -> list[tuple[SceneContext, Split]]:
    """Each frame's stratum and split, stratified over the joint labels.

    The split totals are those of :func:`split_counts`; within each stratum the split shares
    are as close to 80 / 10 / 10 as those totals allow (each stratum's validation and test
    counts are its quota rounded by largest remainder across the strata).
    """
    per_stratum = stratum_counts(n_frames)
    totals = split_counts(n_frames)
    # Validation and test: distribute each split's total over the strata in proportion.
    validation = largest_remainder(totals[Split.VALIDATION], per_stratum.astype(float))
    remaining = per_stratum - validation
    test = largest_remainder(totals[Split.TEST], per_stratum.astype(float))
    test = np.minimum(test, remaining)
    shortfall = totals[Split.TEST] - int(test.sum())
    for index in np.argsort(-(remaining - test), kind="stable")[:shortfall]:
        test[index] += 1
    frames: list[tuple[SceneContext, Split]] = []
    for context, count, n_val, n_test in zip(
        LABEL_GRID, per_stratum, validation, test, strict=True
    ):
        frames += [(context, Split.TRAIN)] * int(count - n_val - n_test)
        frames += [(context, Split.VALIDATION)] * int(n_val)
        frames += [(context, Split.TEST)] * int(n_test)
    return frames
