"""The dataset's JSONL label files and a loader for any folder in that format.

One file per split (``train.jsonl``, ``val.jsonl``, ``test.jsonl``), one JSON object per
line: ``{"image": "images/000123.png", "road_surface": ..., "weather": ...,
"time_of_day": ..., "illumination_assistance": ...}`` — the format of the paper's published
dataset. The loader also accepts ``image_path``, ``file_name`` or ``path`` for the image key
(as other tools write it) and the scenario files' ``snow_slush`` for ``snow``; anything else
is an error naming the file and line. Extra keys are kept as metadata.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vlm_case.context.labels import FIELD_TYPES, SceneContext
from vlm_case.dataset.grid import Split
from vlm_case.user_files import read_text_file
from vlm_case.validation import InvalidInputError

IMAGE_KEYS = ("image", "image_path", "file_name", "path")
LABEL_ALIASES = {"snow_slush": "snow"}


@dataclass(frozen=True)
class LabelledFrame:
    """One record: where the image is, its labels, and any extra fields."""

    image_path: Path
    context: SceneContext
    extra: dict[str, Any] = field(default_factory=dict)


def record_for(image: str, context: SceneContext) -> dict[str, str]:
    """The JSONL record of one frame."""
    return {"image": image, **context.to_json_dict()}


def write_split(path: Path, records: Iterable[dict[str, Any]]) -> None:
    """Write a JSONL file atomically (a reader never sees half of it)."""
    partial = path.with_name(path.name + ".partial")
    with partial.open("w", encoding="utf-8") as stream:
        for record in records:
            stream.write(json.dumps(record, sort_keys=False) + "\n")
    partial.replace(path)


def _frame(directory: Path, source: str, record: Any) -> LabelledFrame:
    if not isinstance(record, dict):
        raise InvalidInputError(f"{source}: expected a JSON object, got {type(record).__name__}")
    keys = [key for key in IMAGE_KEYS if key in record]
    if len(keys) != 1:
        raise InvalidInputError(f"{source}: expected exactly one of {', '.join(IMAGE_KEYS)}")
    image = record[keys[0]]
    if not isinstance(image, str) or not image:
        raise InvalidInputError(f"{source}: {keys[0]} must be a non-empty string")
    labels = {}
    for name in FIELD_TYPES:
        if name not in record:
            raise InvalidInputError(f"{source}: missing {name}")
        value = record[name]
        if not isinstance(value, str):
            raise InvalidInputError(f"{source}: {name} must be a string")
        labels[name] = LABEL_ALIASES.get(value, value)
    try:
        context = SceneContext.from_labels(**labels)
    except ValueError as error:
        raise InvalidInputError(f"{source}: {error}") from None
    extra = {k: v for k, v in record.items() if k not in FIELD_TYPES and k != keys[0]}
    path = Path(image)
    return LabelledFrame(path if path.is_absolute() else directory / path, context, extra)


def read_jsonl(path: Path) -> list[LabelledFrame]:
    """All records of one JSONL file (image paths resolved against its folder)."""
    lines = read_text_file(path, "JSONL label file", InvalidInputError).splitlines()
    frames = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        source = f"{path}:{number}"
        try:
            record = json.loads(line)
        except json.JSONDecodeError as error:
            raise InvalidInputError(f"{source}: not JSON ({error.msg})") from None
        frames.append(_frame(path.parent, source, record))
    return frames


def load_split(directory: Path | str, split: Split | str) -> list[LabelledFrame]:
    """The records of one split of a dataset folder (``DIR/<split>.jsonl``)."""
    try:
        name = Split(split).value
    except ValueError:
        raise InvalidInputError(f"split: {split!r} is not one of train, val, test") from None
    return read_jsonl(Path(directory) / f"{name}.jsonl")
