"""The embedded default backend: a small network shipped in the package, NumPy only.

It asks the loop for 320 x 180 frames, resizes them to the network's 160 x 90 input and
answers the most probable label of each field, with that label's probability as its
confidence. The weights are trained by ``vlm-case classifier train`` (the ``train`` extra)
on rendered frames; the file shipped with the package is ``data/classifier.npz`` beside
this module.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from vlm_case.context.backends.base import (
    BackendAnswer,
    BackendError,
    ContextRequest,
    FrameReading,
    Image,
    answer_frame,
    check_frame,
)
from vlm_case.context.backends.classifier_net import (
    LABELS,
    ClassifierWeights,
    WeightsError,
    forward,
    prepare_input,
    softmax,
)
from vlm_case.context.labels import SceneContext

FRAME_SIZE = (320, 180)
"""(width, height) of the frames the classifier asks the camera for."""


def shipped_weights_path() -> Path:
    """The weights file shipped with the package."""
    return Path(str(resources.files("vlm_case.context.backends").joinpath("data/classifier.npz")))


class ClassifierBackend:
    """Reads the context from a frame with the embedded network.

    Args:
        weights: validated weights.
        latency_s: the latency charged on the simulator clock.
    """

    name = "classifier"

    def __init__(self, weights: ClassifierWeights, latency_s: float = 0.02) -> None:
        self.weights = weights
        self._latency_s = latency_s

    @classmethod
    def load(cls, path: str | Path | None = None, latency_s: float = 0.02) -> ClassifierBackend:
        """The backend over a weights file (the shipped one when ``path`` is None).

        Raises:
            BackendError: the file is missing, truncated, or not these weights.
        """
        source = Path(path) if path is not None else shipped_weights_path()
        try:
            return cls(ClassifierWeights.load(source), latency_s)
        except WeightsError as error:
            raise BackendError(f"classifier: {error}") from None

    @property
    def image_size(self) -> tuple[int, int] | None:
        """The frame size it asks for."""
        return FRAME_SIZE

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """The configured latency."""
        del rng
        return self._latency_s

    def predict(self, image: Any) -> tuple[SceneContext, dict[str, float]]:
        """The context and per-field confidence for one frame of any size.

        Raises:
            ValueError: the image is not an H x W x 3 uint8 array.
        """
        frame = check_frame(image)
        logits = forward(self.weights, prepare_input(frame))
        labels, confidence = {}, {}
        for name, values in LABELS.items():
            probabilities = softmax(logits[name])
            best = int(np.argmax(probabilities))
            labels[name] = values[best]
            confidence[name] = float(probabilities[best])
        return SceneContext.from_labels(**labels), confidence

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """Read one requested frame (a frame of the wrong size or type is refused)."""
        return answer_frame(request, FRAME_SIZE, self._reading)

    def _reading(self, image: Image) -> FrameReading:
        context, confidence = self.predict(image)
        return FrameReading(context, confidence, "/".join(context.to_json_dict().values()))
