"""Where the closed loop gets its scene context: a pluggable source on the simulator clock.

The inference backends (classifier, surrogate, VLMs) and the asynchronous runner arrive with
their own issue; until then the loop reads the simulator's ground truth through
:class:`OracleContextSource`.
"""

from __future__ import annotations

from typing import Protocol

from vlm_case.context.labels import SceneContext


class ContextSource(Protocol):
    """Gives the context in force at a simulator time (None before the first answer)."""

    name: str

    def context_at(self, time_s: float) -> SceneContext | None:
        """The latest valid context at ``time_s``."""


class OracleContextSource:
    """The simulator's ground truth: always the scenario's true context."""

    name = "oracle"

    def __init__(self, truth: SceneContext) -> None:
        self._truth = truth

    def context_at(self, time_s: float) -> SceneContext:
        """The true context, whatever the time."""
        del time_s
        return self._truth
