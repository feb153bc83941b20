"""Context backends built by name; the optional ones imported on demand.

:func:`make_backend` names the extra to install when a backend's dependency is missing. The
names are :data:`vlm_case.context.config.BACKEND_NAMES` (what a configuration may say); this
registry builds each of them.
"""

from __future__ import annotations

from collections.abc import Callable

from vlm_case.context.backends.base import BackendError, ContextBackend
from vlm_case.context.config import BACKEND_NAMES, ContextConfig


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


if set(BACKENDS) != set(BACKEND_NAMES):
    raise RuntimeError(f"the backend registry {sorted(BACKENDS)} lacks a named backend")
