"""One evaluation path for every context reader: the paper's Table 1 on any dataset folder.

A reader is anything with ``predict(image) -> (SceneContext, confidence)`` on a full frame
(the embedded classifier; the VLM backends of the next issue). Each frame is read from disk
at its own size, so the time per frame includes the reader's own resizing, and the result is
the paper's columns: accuracy per field, all-fields accuracy, mean inference time, plus the
predictions per frame.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from vlm_case.context.labels import FIELD_TYPES, SceneContext
from vlm_case.dataset.records import LabelledFrame, load_split
from vlm_case.validation import InvalidInputError


class ContextReader(Protocol):
    """Reads the context of one frame."""

    def predict(self, image: Any) -> tuple[SceneContext, dict[str, float]]:
        """The context and the per-field confidence."""


@dataclass(frozen=True)
class Evaluation:
    """A reader's Table 1 row on a set of frames.

    Attributes:
        frames: how many frames were read.
        field_accuracy: per field, the share read right.
        all_fields_accuracy: the share with every field right.
        mean_inference_s: mean time per frame (the reader's own resizing included; the
            image decoding from disk excluded).
        predictions: per frame, its image, the truth and the reading.
    """

    frames: int
    field_accuracy: dict[str, float]
    all_fields_accuracy: float
    mean_inference_s: float
    predictions: list[dict[str, Any]]

    def to_json(self) -> dict[str, Any]:
        """The row as plain values (the predictions left out)."""
        return {
            "frames": self.frames,
            "field_accuracy": self.field_accuracy,
            "all_fields_accuracy": self.all_fields_accuracy,
            "mean_inference_s": self.mean_inference_s,
        }


def _image(frame: LabelledFrame) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(frame.image_path) as image:
            return np.asarray(image.convert("RGB"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError) as error:
        raise InvalidInputError(f"{frame.image_path}: cannot read the image ({error})") from None


def evaluate(reader: ContextReader, frames: Iterable[LabelledFrame]) -> Evaluation:
    """Read every frame and score the readings against the labels."""
    right = dict.fromkeys(FIELD_TYPES, 0)
    all_right, count, elapsed = 0, 0, 0.0
    predictions: list[dict[str, Any]] = []
    for frame in frames:
        image = _image(frame)
        start = time.perf_counter()
        context, confidence = reader.predict(image)
        elapsed += time.perf_counter() - start
        truth = frame.context.to_json_dict()
        reading = context.to_json_dict()
        hits = {name: truth[name] == reading[name] for name in FIELD_TYPES}
        for name, hit in hits.items():
            right[name] += hit
        all_right += all(hits.values())
        count += 1
        predictions.append(
            {
                "image": str(frame.image_path),
                "truth": truth,
                "prediction": reading,
                "confidence": confidence,
            }
        )
    if count == 0:
        raise InvalidInputError("no frames to evaluate")
    return Evaluation(
        frames=count,
        field_accuracy={name: hits / count for name, hits in right.items()},
        all_fields_accuracy=all_right / count,
        mean_inference_s=elapsed / count,
        predictions=predictions,
    )


def evaluate_folder(reader: ContextReader, directory: Path, split: str) -> Evaluation:
    """:func:`evaluate` on one split of a dataset folder, or ``all`` of them."""
    splits = ("train", "val", "test") if split == "all" else (split,)
    frames = [
        frame
        for name in splits
        if split != "all" or (Path(directory) / f"{name}.jsonl").exists()
        for frame in load_split(directory, name)
    ]
    return evaluate(reader, frames)


def write_predictions(evaluation: Evaluation, path: Path) -> Path:
    """The predictions as JSONL, one frame per line (written atomically)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.partial")
    with partial.open("w", encoding="utf-8") as stream:
        for record in evaluation.predictions:
            stream.write(json.dumps(record) + "\n")
    partial.replace(path)
    return path
