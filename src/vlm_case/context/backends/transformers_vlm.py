"""The ``transformers`` backend: a Qwen3-VL checkpoint (and a LoRA adapter) in this process.

The frame and the prompt P go through the checkpoint's chat template and image processor
(:mod:`vlm_model`); the answer is decoded constrained to the answer's template, so it is
always a valid context with a per-field confidence, or freely, when the text goes through the
parser like any server's answer (:mod:`vlm_decoding`). Needs the ``vlm`` extra (PyTorch,
transformers, peft); a GPU for the real 8B model.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from vlm_case.context.backends.base import (
    BackendAnswer,
    ContextRequest,
    FrameReading,
    answer_frame,
    check_frame,
    reading_of_text,
)
from vlm_case.context.backends.config import Decoding, TransformersConfig
from vlm_case.context.labels import SceneContext
from vlm_case.context.prompt import CONTEXT_PROMPT


class TransformersBackend:
    """Reads the context with a Qwen3-VL model run by ``transformers``.

    Args:
        config: checkpoint, adapter, device, dtype, decoding and image settings.
        model, processor: an already loaded model and its :class:`VlmProcessor` (loaded from
            ``config`` when None; fine-tuning hands over the model it is training).
        prompt: the instruction prompt (P by default).
    """

    name = "transformers"

    def __init__(
        self,
        config: TransformersConfig,
        model: Any = None,
        processor: Any = None,
        prompt: str = CONTEXT_PROMPT,
    ) -> None:
        from vlm_case.context.backends.vlm_model import load_processor, shared_model

        self.config = config
        self.prompt = prompt
        self.processor = (
            processor
            if processor is not None
            else load_processor(config.model, config.max_pixels, config.local_files_only)
        )
        if model is None:
            # Loaded once per process and shared by every run's backend; its lock keeps
            # readings one at a time (the model holds per-image state between the passes of
            # one answer, and a timed-out worker may still be inside one).
            model, self._lock = shared_model(
                config.model, config.adapter, config.device, config.dtype, config.local_files_only
            )
        else:
            self._lock = threading.Lock()
        self.model = model

    @property
    def image_size(self) -> tuple[int, int]:
        """The frames it asks the loop for (width, height)."""
        return self.config.image_size

    def simulated_latency_s(self, rng: np.random.Generator) -> float:
        """The configured latency (a GPU's wall time is not deterministic)."""
        del rng
        return self.config.latency_s

    def read(self, image: np.ndarray) -> FrameReading:
        """Context (or None, with the error), confidence and raw text for one frame of any
        size."""
        with self._lock:
            return self._read(image)

    def _read(self, image: np.ndarray) -> FrameReading:
        from vlm_case.context.backends.vlm_decoding import constrained_answer, free_answer

        inputs = self.processor.encode(image, self.prompt)
        if self.config.decoding is Decoding.CONSTRAINED:
            reading = constrained_answer(self.model, self.processor, inputs)
            context = SceneContext.from_labels(**reading.labels)
            return FrameReading(context, reading.confidence, reading.text)
        return reading_of_text(
            free_answer(self.model, self.processor, inputs, self.config.max_new_tokens)
        )

    def infer(self, request: ContextRequest) -> BackendAnswer:
        """Read one frame of the configured size; every failure is an answer with its error."""
        return answer_frame(request, self.image_size, self.read)

    def predict(self, image: Any) -> tuple[SceneContext | None, dict[str, float]]:
        """The evaluation reader's interface: a frame of any size (H x W x 3, uint8)."""
        reading = self.read(check_frame(image))
        return reading.context, reading.confidence
