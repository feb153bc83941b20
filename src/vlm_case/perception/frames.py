"""A dataset split as network inputs: every frame resized once, labels as class indices."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.backends.classifier_net import INPUT_SIZE, LABELS, prepare_input
from vlm_case.dataset.records import LabelledFrame, load_split
from vlm_case.validation import InvalidInputError


@dataclass(frozen=True)
class FrameSet:
    """Frames of one or more splits, ready for a network.

    Attributes:
        images: N x H x W x 3 ``uint8``, at the network's input size.
        labels: per field, the index of each frame's label in :data:`LABELS`.
        records: the frames as listed (image path, context, extras).
    """

    images: NDArray[np.uint8]
    labels: dict[str, NDArray[np.int64]]
    records: list[LabelledFrame]

    def __len__(self) -> int:
        return len(self.records)


def _load_one(frame: LabelledFrame) -> NDArray[np.uint8]:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(frame.image_path) as image:
            array = np.asarray(image.convert("RGB"), dtype=np.uint8)
    except (OSError, UnidentifiedImageError) as error:
        raise InvalidInputError(f"{frame.image_path}: cannot read the image ({error})") from None
    return prepare_input(array)


def load_frames(directory: Path, splits: tuple[str, ...]) -> FrameSet:
    """The frames of ``splits`` of a dataset folder, resized to the network's input.

    Raises:
        InvalidInputError: a split file or an image cannot be read.
    """
    records = [frame for split in splits for frame in load_split(directory, split)]
    if not records:
        raise InvalidInputError(f"{directory}: no frames in {', '.join(splits)}")
    with ThreadPoolExecutor(max_workers=min(8, os.cpu_count() or 1)) as pool:
        images = list(pool.map(_load_one, records))
    width, height = INPUT_SIZE
    stacked = np.stack(images) if images else np.empty((0, height, width, 3), np.uint8)
    labels = {
        name: np.array(
            [values.index(str(getattr(frame.context, name))) for frame in records],
            dtype=np.int64,
        )
        for name, values in LABELS.items()
    }
    return FrameSet(stacked, labels, records)
