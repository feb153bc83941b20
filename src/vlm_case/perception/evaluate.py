"""One evaluation path for every context reader: the paper's Table 1 on any dataset folder.

A reader is anything with ``predict(image) -> (SceneContext | None, confidence)`` on a full
frame: the embedded classifier, the ``transformers`` VLM (zero-shot or with a LoRA adapter).
Any other context backend (``surrogate``, ``openai``, ``oracle``) is asked as the loop asks
it: the frame resized to the size it wants, in a request that carries the label as the
simulator's truth (which only the stand-ins for perception look at), its answer validated
like any answer in the loop. A reading of None (an answer rejected) counts as wrong on every
field. Each frame is read from disk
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

from vlm_case.context.backends.base import ContextBackend, ContextRequest, validate_answer
from vlm_case.context.labels import FIELD_TYPES, SceneContext
from vlm_case.dataset.records import LabelledFrame, load_split
from vlm_case.validation import InvalidInputError


class ContextReader(Protocol):
    """Reads the context of one frame."""

    def predict(self, image: Any) -> tuple[SceneContext | None, dict[str, float]]:
        """The context (None if no valid one was read) and the per-field confidence."""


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


def read_frame_image(frame: LabelledFrame) -> np.ndarray:
    """A frame's image as H x W x 3 uint8 RGB."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(frame.image_path) as image:
            return np.asarray(image.convert("RGB"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError) as error:
        raise InvalidInputError(f"{frame.image_path}: cannot read the image ({error})") from None


def _ask_backend(
    backend: ContextBackend, image: np.ndarray, truth: SceneContext, frame_id: int
) -> tuple[SceneContext | None, dict[str, float]]:
    from PIL import Image

    size = backend.image_size
    if size is not None and (image.shape[1], image.shape[0]) != size:
        resized = Image.fromarray(image, mode="RGB").resize(size, Image.Resampling.BILINEAR)
        image = np.asarray(resized, dtype=np.uint8)
    request = ContextRequest(frame_id, 0.0, image, truth)
    answer = backend.infer(request)
    if validate_answer(answer, request):
        return None, {}
    return answer.context, dict(answer.confidence)


def evaluate(reader: ContextReader | ContextBackend, frames: Iterable[LabelledFrame]) -> Evaluation:
    """Read every frame and score the readings against the labels."""
    right = dict.fromkeys(FIELD_TYPES, 0)
    all_right, count, elapsed = 0, 0, 0.0
    predictions: list[dict[str, Any]] = []
    for frame in frames:
        image = read_frame_image(frame)
        start = time.perf_counter()
        if hasattr(reader, "predict"):
            context, confidence = reader.predict(image)
        else:
            context, confidence = _ask_backend(reader, image, frame.context, count)
        elapsed += time.perf_counter() - start
        truth = frame.context.to_json_dict()
        reading = context.to_json_dict() if context is not None else None
        hits = {name: reading is not None and truth[name] == reading[name] for name in FIELD_TYPES}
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


def evaluate_folder(
    reader: ContextReader | ContextBackend, directory: Path, split: str
) -> Evaluation:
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
