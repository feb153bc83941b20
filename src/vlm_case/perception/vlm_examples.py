"""Training examples for the VLM: a frame and the prompt in, the canonical answer out.

Each example is the prompt's tokens (image placeholders expanded) followed by the answer's
tokens and the end-of-turn token. The loss is taken on the answer only: every prompt position
carries the label -100, which the cross-entropy ignores, so the model learns what to answer,
not to reproduce the prompt or the image tokens.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vlm_case.context.answer import answer_text
from vlm_case.context.backends.vlm_model import VlmProcessor
from vlm_case.context.labels import SceneContext
from vlm_case.context.prompt import CONTEXT_PROMPT

IGNORED = -100
"""The label the cross-entropy skips."""


def training_example(
    processor: VlmProcessor, image: np.ndarray, context: SceneContext, prompt: str = CONTEXT_PROMPT
) -> dict[str, Any]:
    """The model inputs and labels for one frame whose true context is ``context``."""
    import torch

    inputs = processor.encode(image, prompt)
    answer = [*processor.answer_ids(answer_text(context)), processor.end_of_turn_id]
    prompt_ids = inputs["input_ids"]
    answer_ids = torch.tensor([answer], dtype=prompt_ids.dtype)
    prompt_length = prompt_ids.shape[1]
    labels = torch.full((1, prompt_length + len(answer)), IGNORED, dtype=prompt_ids.dtype)
    labels[0, prompt_length:] = answer_ids[0]
    input_ids = torch.cat([prompt_ids, answer_ids], dim=1)
    return {
        "input_ids": input_ids,
        "attention_mask": torch.ones_like(input_ids),
        "mm_token_type_ids": torch.cat(
            [inputs["mm_token_type_ids"], torch.zeros_like(answer_ids)], dim=1
        ),
        "pixel_values": inputs["pixel_values"],
        "image_grid_thw": inputs["image_grid_thw"],
        "labels": labels,
    }
