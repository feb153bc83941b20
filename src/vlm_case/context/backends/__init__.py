"""Context backends behind one protocol, built by name; optional ones imported on demand.

``oracle`` (the simulator's truth), ``surrogate`` (a VLM's measured errors and latency) and
``classifier`` (the embedded default, NumPy only) come with the package; ``openai`` asks a VLM
behind any OpenAI-compatible server (the ``openai`` extra) and ``transformers`` runs a Qwen3-VL
checkpoint in process (the ``vlm`` extra). The protocol is :mod:`.base`, the settings
:mod:`.config`, and :mod:`.registry` builds a backend by name (:func:`~.registry.make_backend`
names the extra to install when a backend's dependency is missing).
"""

from __future__ import annotations

from vlm_case.context.backends.base import (
    BackendAnswer,
    BackendError,
    ContextBackend,
    ContextRequest,
    check_image,
    validate_answer,
)

__all__ = [
    "BackendAnswer",
    "BackendError",
    "ContextBackend",
    "ContextRequest",
    "check_image",
    "validate_answer",
]
