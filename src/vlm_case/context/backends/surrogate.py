"""The surrogate: a VLM's measured per-field accuracy and latency, sampled around the truth.

For perception-error studies without a model: each field of the true context is kept with
its accuracy and otherwise replaced by one of the field's other labels, at random, or by the
one label its error mode names (snow read as dry, fog read as clear). The draws
of frame ``i`` come from ``default_rng([seed, i])``, so a run is the same for its seed
whatever order or thread the frames are read in.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from vlm_case.context.backends.base import BackendAnswer, ContextRequest
from vlm_case.context.backends.config import (
    SURROGATE_ACCURACY_FIELDS,
    SurrogateConfig,
    SurrogateErrorMode,
)
from vlm_case.context.labels import FIELD_TYPES, RoadSurface, SceneContext, Weather

DIRECTED_ERRORS: dict[SurrogateErrorMode, tuple[str, object]] = {
    SurrogateErrorMode.SNOW_AS_DRY: ("road_surface", RoadSurface.DRY),
    SurrogateErrorMode.FOG_AS_CLEAR: ("weather", Weather.CLEAR),
}
"""The field each directed error mode misreads, and the label it reads instead."""


class SurrogateBackend:
    """Samples answers with :class:`SurrogateConfig`'s accuracies and latency.

    Args:
        config: accuracies, latency and reported confidence.
        seed: the run's seed.
    """

    name = "surrogate"

    def __init__(self, config: SurrogateConfig, seed: int = 0) -> None:
        self.config = config
        self._seed = seed
        self._accuracy = {
            name: float(getattr(config, attribute))
            for name, attribute in SURROGATE_ACCURACY_FIELDS.items()
        }

    @property
    def image_size(self) -> tuple[int, int] | None:
        """The surrogate reads no image."""
        return None

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """A latency drawn from the measured distribution."""
        c = self.config
        return max(c.latency_min_s, float(rng.normal(c.latency_mean_s, c.latency_std_s)))

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """The truth with each field wrong as often as measured."""
        rng = np.random.default_rng([self._seed, request.frame_id])
        directed = DIRECTED_ERRORS.get(self.config.error_mode)
        changes: dict[str, Any] = {}
        for name, kind in FIELD_TYPES.items():
            true = getattr(request.truth, name)
            if rng.random() >= self._accuracy[name]:
                if directed is not None and directed[0] == name and true is not directed[1]:
                    changes[name] = directed[1]
                    continue
                others = [label for label in kind if label is not true]
                changes[name] = others[int(rng.integers(len(others)))]
        context: SceneContext = replace(request.truth, **changes)
        return BackendAnswer(
            frame_id=request.frame_id,
            context=context,
            confidence=dict.fromkeys(FIELD_TYPES, self.config.confidence),
            raw="/".join(context.to_json_dict().values()),
        )
