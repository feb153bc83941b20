"""The label grid, the stratified split, and the JSONL loader."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest

from vlm_case.context.labels import RoadSurface, SceneContext
from vlm_case.dataset.grid import LABEL_GRID, Split, assign_splits
from vlm_case.dataset.plan import plan_dataset
from vlm_case.dataset.records import load_split, read_jsonl, record_for, write_split
from vlm_case.sim.camera.weather import labels_for
from vlm_case.validation import InvalidInputError


def test_the_paper_sized_dataset_splits_8448_1056_1056_within_every_stratum() -> None:
    frames = assign_splits(10_560)
    assert Counter(split for _, split in frames) == {
        Split.TRAIN: 8448,
        Split.VALIDATION: 1056,
        Split.TEST: 1056,
    }
    per_stratum = Counter(frames)
    for context in LABEL_GRID:
        assert per_stratum[(context, Split.TRAIN)] == 264
        assert per_stratum[(context, Split.VALIDATION)] == 33
        assert per_stratum[(context, Split.TEST)] == 33


@pytest.mark.parametrize("n", [1, 7, 32, 100, 333, 1000])
def test_other_sizes_are_split_proportionally_and_evenly(n: int) -> None:
    frames = assign_splits(n)
    assert len(frames) == n
    splits = Counter(split for _, split in frames)
    for split, share in ((Split.TRAIN, 0.8), (Split.VALIDATION, 0.1), (Split.TEST, 0.1)):
        assert abs(splits[split] - share * n) < 1.0
    strata = Counter(context for context, _ in frames)
    assert max(strata.values()) - min(strata.get(c, 0) for c in LABEL_GRID) <= 1
    for split in (Split.VALIDATION, Split.TEST):  # each split's frames spread over the strata
        counts = Counter(context for context, s in frames if s is split)
        assert max(counts.values(), default=0) - min(counts.get(c, 0) for c in LABEL_GRID) <= 1


def test_the_plan_is_deterministic_and_its_conditions_carry_the_labels() -> None:
    first, again = plan_dataset(200, seed=4), plan_dataset(200, seed=4)
    assert first == again
    assert plan_dataset(200, seed=5) != first
    assert all(labels_for(frame.conditions) == frame.context for frame in first)
    assert {frame.town for frame in first} == {"town03", "town04"}


def test_records_round_trip(tmp_path: Path) -> None:
    context = SceneContext.from_labels("snow", "clear", "night", "strong")
    write_split(tmp_path / "train.jsonl", [record_for("images/000001.png", context)])
    (frame,) = load_split(tmp_path, "train")
    assert frame.context == context
    assert frame.image_path == tmp_path / "images/000001.png"


def test_the_loader_reads_other_tools_records(tmp_path: Path) -> None:
    lines = [
        {
            "file_name": "a.jpg",
            "road_surface": "snow_slush",
            "weather": "clear",
            "time_of_day": "day",
            "illumination_assistance": "none",
            "town": "Town04",
        },
        {
            "image_path": "/abs/b.png",
            "road_surface": "wet",
            "weather": "heavy_rain",
            "time_of_day": "night",
            "illumination_assistance": "partial",
        },
    ]
    path = tmp_path / "labels.jsonl"
    path.write_text("\n".join(json.dumps(line) for line in lines) + "\n\n", encoding="utf-8")
    first, second = read_jsonl(path)
    assert first.context.road_surface is RoadSurface.SNOW
    assert first.extra == {"town": "Town04"}
    assert second.image_path == Path("/abs/b.png")


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("not json", "labels.jsonl:1: not JSON"),
        ("[1, 2]", "expected a JSON object"),
        ('{"road_surface": "dry"}', "expected exactly one of image"),
        ('{"image": "a", "image_path": "b"}', "expected exactly one of image"),
        (
            '{"image": "a.png", "road_surface": "dry", "weather": "clear", "time_of_day": "day"}',
            "missing illumination_assistance",
        ),
        (
            '{"image": "a.png", "road_surface": "ice", "weather": "clear", "time_of_day": "day",'
            ' "illumination_assistance": "none"}',
            "road_surface: 'ice' is not one of",
        ),
    ],
)
def test_bad_records_are_named_by_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "labels.jsonl"
    path.write_text(line + "\n", encoding="utf-8")
    with pytest.raises(InvalidInputError, match=message):
        read_jsonl(path)


def test_an_unknown_split_is_refused(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match="split"):
        load_split(tmp_path, "holdout")
