"""The context in force: what the perception pipeline hands the controller at each step.

A leaf (labels only), so that the controller interface (:mod:`vlm_case.control.base`)
depends on the value, not on the asynchronous runner that produces it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from vlm_case.context.labels import SceneContext


class ContextStatus(enum.StrEnum):
    """Where the context in force comes from."""

    WAITING = "waiting"  # no answer accepted yet: the most conservative context
    CURRENT = "current"  # from an accepted answer, within the staleness limit
    STALE = "stale"  # the last one grew too old: the most conservative context


@dataclass(frozen=True, slots=True)
class ContextInForce:
    """The context the controller is handed, with how old it is and where it comes from.

    Attributes:
        context: the context in force.
        age_s: time since the frame of the last accepted answer was captured (inf before
            the first).
        status: waiting, current or stale.
    """

    context: SceneContext
    age_s: float
    status: ContextStatus
