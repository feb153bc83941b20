"""The one protocol every context backend speaks: a frame in, a validated context out.

A backend receives a :class:`ContextRequest` (an image as a ``uint8`` H x W x 3 array when it
needs one, the frame's id, and the simulator's truth for the backends that stand in for
perception) and returns a :class:`BackendAnswer`: the context it read (or why it read none),
a confidence per field and the latency it incurred. The runner validates every answer before
it can reach the safeguard (:func:`validate_answer`); nothing a backend returns is trusted.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.labels import FIELD_TYPES, SceneContext
from vlm_case.context.parser import ContextParseError, parse_context
from vlm_case.validation import UnavailableError

Image = NDArray[np.uint8]
"""A camera frame: H x W x 3, ``uint8``, RGB."""


class BackendError(UnavailableError):
    """A backend cannot be built (a missing optional dependency, a bad weights file)."""


@dataclass(frozen=True)
class ContextRequest:
    """One frame to read.

    Attributes:
        frame_id: unique per run; an answer must name the frame it reads.
        time_s: when the frame was captured (simulator or wall clock).
        image: the frame, or None for a backend that needs none.
        truth: the simulator's true context at the car (for the oracle and the surrogate;
            a backend that reads the image must not look at it).
    """

    frame_id: int
    time_s: float
    image: Image | None
    truth: SceneContext


@dataclass(frozen=True)
class BackendAnswer:
    """What a backend made of one frame.

    Attributes:
        frame_id: the request's frame id.
        context: the context read, or None if none could be read.
        confidence: per field (the keys of :data:`FIELD_TYPES`), in [0, 1].
        latency_s: the wall time the backend spent.
        raw: the backend's raw output (a model's text), for the log.
        error: why no context was read ("" if one was).
    """

    frame_id: int
    context: SceneContext | None
    confidence: dict[str, float] = field(default_factory=dict)
    latency_s: float = 0.0
    raw: str = ""
    error: str = ""


class ContextBackend(Protocol):
    """Anything that reads the scene context of a frame."""

    name: str

    @property
    def image_size(self) -> tuple[int, int] | None:
        """(width, height) of the frames it wants, or None if it needs no image."""

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """The latency to charge on the simulator clock for one answer (deterministic per rng)."""

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """Read one frame (may be slow: the runner calls it off the control step)."""


def validate_answer(answer: object, request: ContextRequest) -> str:
    """Why an answer must be rejected ("" if it may pass to the safeguard).

    It must be a :class:`BackendAnswer` for this frame, with a :class:`SceneContext` of
    allowed labels, confidences for known fields within [0, 1], and a finite latency.
    """
    if not isinstance(answer, BackendAnswer):
        return f"not a BackendAnswer: {type(answer).__name__}"
    if answer.frame_id != request.frame_id:
        return f"answer for frame {answer.frame_id!r}, not the requested {request.frame_id}"
    # A backend's annotations are promises, not checks: read every field as untrusted.
    context: object = answer.context
    confidence: object = answer.confidence
    if context is None:
        return answer.error or "no context"
    if not isinstance(context, SceneContext):
        return f"context is not a SceneContext: {type(context).__name__}"
    try:
        SceneContext.from_labels(**context.to_json_dict())
    except (TypeError, ValueError, AttributeError) as error:
        return f"invalid context: {error}"
    if not isinstance(confidence, dict):
        return "confidence is not a mapping"
    for name, value in confidence.items():
        if name not in FIELD_TYPES:
            return f"confidence for unknown field {name!r}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"confidence of {name} is not a number"
        if not 0.0 <= float(value) <= 1.0:
            return f"confidence of {name} is {value!r}, outside [0, 1]"
    latency = answer.latency_s
    if isinstance(latency, bool) or not isinstance(latency, int | float):
        return "latency is not a number"
    if not math.isfinite(latency) or latency < 0.0:
        return f"latency is {latency!r}"
    return ""


def check_image(image: object, size: tuple[int, int]) -> Image:
    """``image`` as an H x W x 3 ``uint8`` array of (width, height) ``size``.

    Raises:
        ValueError: wrong type, dtype, shape or size (the message says which).
    """
    if not isinstance(image, np.ndarray):
        raise ValueError(f"image: expected a NumPy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise ValueError(f"image: expected dtype uint8, got {image.dtype}")
    width, height = size
    if image.shape != (height, width, 3):
        raise ValueError(f"image: expected shape ({height}, {width}, 3), got {image.shape}")
    return image


def check_frame(image: object) -> Image:
    """``image`` as an H x W x 3 ``uint8`` array of any size (what an evaluation reads).

    Raises:
        ValueError: wrong type, dtype or shape (the message says which).
    """
    if not isinstance(image, np.ndarray) or image.ndim != 3:
        raise ValueError("image: expected an H x W x 3 uint8 array")
    return check_image(image, (image.shape[1], image.shape[0]))


@dataclass(frozen=True, slots=True)
class FrameReading:
    """What an image reader made of one checked frame: the context (or None, with the
    error), a confidence per field, and its raw output for the log."""

    context: SceneContext | None
    confidence: dict[str, float]
    raw: str = ""
    error: str = ""


def reading_of_text(text: str) -> FrameReading:
    """A model's text answer, parsed strictly: its context with confidence 1 per field (a
    text answer carries no calibrated probability: 1 says "as answered", the safeguard does
    the rest), or why it is not a valid answer."""
    try:
        context = parse_context(text)
    except ContextParseError as error:
        return FrameReading(None, {}, text, f"invalid answer ({error.kind}): {error}")
    return FrameReading(context, dict.fromkeys(FIELD_TYPES, 1.0), text)


def answer_frame(
    request: ContextRequest, size: tuple[int, int], read: Callable[[Image], FrameReading]
) -> BackendAnswer:
    """The answer of a reader of ``size`` frames to one request: a frame of the wrong type or
    size is refused (an answer with the error, no latency); any other is ``read``, timed."""
    start = time.perf_counter()
    try:
        image = check_image(request.image, size)
    except ValueError as bad_image:
        return BackendAnswer(request.frame_id, None, error=str(bad_image))
    reading = read(image)
    return BackendAnswer(
        request.frame_id,
        reading.context,
        reading.confidence,
        time.perf_counter() - start,
        raw=reading.raw,
        error=reading.error,
    )
