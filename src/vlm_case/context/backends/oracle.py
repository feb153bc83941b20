"""The oracle: the simulator's true context under the car, at once (or after a set latency)."""

from __future__ import annotations

import numpy as np

from vlm_case.context.backends.base import BackendAnswer, ContextRequest
from vlm_case.context.labels import FIELD_TYPES


class OracleBackend:
    """Answers the truth the request carries (a route whose surface changes is answered at
    the car's position), with full confidence.

    Args:
        latency_s: the latency charged on the simulator clock.
    """

    name = "oracle"

    def __init__(self, latency_s: float = 0.0) -> None:
        self._latency_s = latency_s

    @property
    def image_size(self) -> tuple[int, int] | None:
        """The oracle reads no image."""
        return None

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """The configured latency."""
        del rng
        return self._latency_s

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """The truth."""
        return BackendAnswer(
            frame_id=request.frame_id,
            context=request.truth,
            confidence=dict.fromkeys(FIELD_TYPES, 1.0),
        )
