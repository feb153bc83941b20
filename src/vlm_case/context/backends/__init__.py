"""Context backends behind one protocol, built by name; optional ones imported on demand.

``oracle`` (the simulator's truth), ``surrogate`` (a VLM's measured errors and latency) and
``classifier`` (the embedded default, NumPy only) come with the package; ``openai`` asks a VLM
behind any OpenAI-compatible server (the ``openai`` extra) and ``transformers`` runs a Qwen3-VL
checkpoint in process (the ``vlm`` extra). :func:`make_backend` names the
extra to install when a backend's dependency is missing.
"""

from __future__ import annotations

from collections.abc import Callable

from vlm_case.context.backends.base import (
    BackendAnswer,
    BackendError,
    ContextBackend,
    ContextRequest,
    check_image,
    validate_answer,
)
from vlm_case.context.settings import ContextConfig


def _oracle(config: ContextConfig, seed: int) -> ContextBackend:
    from vlm_case.context.backends.oracle import OracleBackend

    del seed
    return OracleBackend(config.oracle_latency_s)


def _surrogate(config: ContextConfig, seed: int) -> ContextBackend:
    from vlm_case.context.backends.surrogate import SurrogateBackend

    return SurrogateBackend(config.surrogate, seed)


def _classifier(config: ContextConfig, seed: int) -> ContextBackend:
    from vlm_case.context.backends.classifier import ClassifierBackend

    del seed
    return ClassifierBackend.load(config.classifier_weights, config.classifier_latency_s)


def _openai(config: ContextConfig, seed: int) -> ContextBackend:
    from vlm_case.context.backends.openai_server import OpenAIServerBackend

    del seed
    return OpenAIServerBackend(config.openai)


def _transformers(config: ContextConfig, seed: int) -> ContextBackend:
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    del seed
    return TransformersBackend(config.transformers)


BACKENDS: dict[str, Callable[[ContextConfig, int], ContextBackend]] = {
    "oracle": _oracle,
    "surrogate": _surrogate,
    "classifier": _classifier,
    "openai": _openai,
    "transformers": _transformers,
}
"""Known backends by name."""


def make_backend(config: ContextConfig, seed: int = 0) -> ContextBackend:
    """The backend ``config.backend`` names, built for a run with ``seed``.

    Raises:
        BackendError: unknown name, a missing optional dependency or a bad weights file.
    """
    try:
        factory = BACKENDS[config.backend]
    except KeyError:
        known = ", ".join(sorted(BACKENDS))
        raise BackendError(f"unknown context backend {config.backend!r}; known: {known}") from None
    return factory(config, seed)


__all__ = [
    "BACKENDS",
    "BackendAnswer",
    "BackendError",
    "ContextBackend",
    "ContextRequest",
    "check_image",
    "make_backend",
    "validate_answer",
]
