"""The one canonical answer text: what a VLM is taught to write and what decoding enforces.

A context is answered as ``json.dumps`` writes it: ``{"road_surface": "wet", "weather":
"heavy_rain", "time_of_day": "night", "illumination_assistance": "partial"}``. The text
around the four values is fixed, so an answer is a template with four slots; fine-tuning
teaches exactly this text, and constrained decoding scores only the labels of each slot
(:func:`answer_through`). The parser accepts this text like any other valid answer.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

from vlm_case.context.labels import FIELD_TYPES, SceneContext

FIELD_NAMES: tuple[str, ...] = tuple(FIELD_TYPES)
"""The slots in the order they are answered."""


def field_labels(index: int) -> tuple[str, ...]:
    """The allowed labels of slot ``index``, in their declared order."""
    return tuple(member.value for member in FIELD_TYPES[FIELD_NAMES[index]])


def _key_part(index: int) -> str:
    opening = "{" if index == 0 else ", "
    return f'{opening}{json.dumps(FIELD_NAMES[index])}: "'


def answer_through(labels: Sequence[str]) -> str:
    """The answer's text through the last of ``labels`` and the fixed text after it.

    With the labels of the first k slots it ends where slot k+1's value begins (or with the
    closing brace after the fourth): ``answer_through(["wet"])`` is
    ``{"road_surface": "wet", "weather": "``. Including the text after a value lets a
    tokenizer merge a closing quote with what follows, as it will in the full answer.

    Raises:
        ValueError: more than four labels, or a label not allowed in its slot.
    """
    if len(labels) > len(FIELD_NAMES):
        raise ValueError(f"an answer has {len(FIELD_NAMES)} values, got {len(labels)}")
    parts = []
    for index, label in enumerate(labels):
        if label not in field_labels(index):
            raise ValueError(f"{FIELD_NAMES[index]}: {label!r} is not an allowed label")
        parts.append(_key_part(index) + label + '"')
    after = _key_part(len(labels)) if len(labels) < len(FIELD_NAMES) else "}"
    return "".join(parts) + after


def answer_text(context: SceneContext) -> str:
    """The canonical answer for a context (the whole JSON object)."""
    return answer_through([context.to_json_dict()[name] for name in FIELD_NAMES])
