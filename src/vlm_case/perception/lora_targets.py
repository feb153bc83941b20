"""Which layers the paper's LoRA adapts: query and value projections of the last decoder layers.

The paper adapts ``q_proj`` and ``v_proj`` of the last twelve transformer layers of the
language model (layers 24-35 of Qwen3-VL-8B's 36); the vision tower is left alone. The layer
count is read from the loaded model's configuration, never assumed, and the result is the exact
module names, so PEFT adapts those and nothing else.
"""

from __future__ import annotations

import re
from typing import Any

_ATTENTION = re.compile(
    r"^(?P<layers>(?:.+\.)?language_model\.(?:.+\.)?layers)\.(?P<index>\d+)\.self_attn\."
    r"(?P<projection>[a-z_]+)$"
)


def decoder_layer_count(model: Any) -> int:
    """The number of decoder layers of the language model, from its configuration."""
    config = getattr(model.config, "text_config", model.config)
    return int(config.num_hidden_layers)


def lora_target_modules(
    model: Any, last_layers: int, projections: tuple[str, ...] = ("q_proj", "v_proj")
) -> list[str]:
    """The full names of ``projections`` in the language model's last ``last_layers`` layers.

    Raises:
        ValueError: ``last_layers`` is not between 1 and the layer count, or the model does
            not have exactly those modules (not a Qwen-style decoder).
    """
    count = decoder_layer_count(model)
    if isinstance(last_layers, bool) or not 1 <= last_layers <= count:
        raise ValueError(
            f"last_layers: expected 1..{count} (the model's layers), got {last_layers}"
        )
    first = count - last_layers
    names = []
    for name, _ in model.named_modules():
        match = _ATTENTION.match(name)
        if match and match["projection"] in projections and int(match["index"]) >= first:
            names.append(name)
    expected = last_layers * len(projections)
    if len(names) != expected:
        raise ValueError(
            f"found {len(names)} of the {expected} modules {', '.join(projections)} in "
            f"language-model layers {first}..{count - 1}; is this a Qwen3-VL model?"
        )
    return sorted(names, key=lambda name: (int(_ATTENTION.match(name)["index"]), name))  # type: ignore[index]
