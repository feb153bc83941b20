"""One solver call's result as a value: what it delivered, and whether to keep its iterate."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

WARM_START_BOUND = 1e5
"""An RTI iterate with any entry beyond this is dropped rather than kept as a warm start."""


class AttemptKind(enum.StrEnum):
    """What one solver call delivered."""

    USABLE = "usable"  # converged, or stopped at a primal-feasible iterate
    UNUSABLE = "unusable"  # stopped elsewhere; the fallback (or the backup) must act
    ERROR = "error"  # the solver raised


@dataclass(frozen=True)
class SolveAttempt:
    """One solver call's result (the caller decides what to keep of it).

    Attributes:
        kind: usable, unusable or error.
        rti: whether it was a real-time iteration (whose iterate is kept even when unusable).
        backup: whether it was the RTI backup of a failed primary solve.
        solution, constraints, multipliers: the solver's iterate (empty after an error).
        iterations: solver iterations.
        status: the solver's return status (or the error).
        reason: a sentence for the diagnostics when unusable.
        accel_mps2, steer_rad: the first action of the plan.
    """

    kind: AttemptKind
    rti: bool
    backup: bool
    solution: np.ndarray
    constraints: np.ndarray
    multipliers: tuple[np.ndarray, np.ndarray]
    iterations: int
    status: str
    reason: str
    accel_mps2: float
    steer_rad: float

    @property
    def usable(self) -> bool:
        """Whether the first action may be applied."""
        return self.kind is AttemptKind.USABLE

    @property
    def keeps_iterate(self) -> bool:
        """Whether the iterate is the next warm start.

        A usable plan is. In the RTI mode an unusable iterate is too (the iteration goes on
        improving it from step to step) while it stays bounded. The RTI backup's unusable
        iterate is not: warm-starting fatrop from a far-infeasible point sent it into a
        restoration phase that never returned (found by fuzzing the controller).
        """
        if self.usable:
            return True
        if self.kind is AttemptKind.ERROR or not self.rti or self.backup:
            return False
        return bool(np.abs(self.solution).max(initial=0.0) < WARM_START_BOUND)


def error_attempt(message: str, rti: bool, backup: bool) -> SolveAttempt:
    empty = np.empty(0)
    return SolveAttempt(
        AttemptKind.ERROR,
        rti,
        backup,
        empty,
        empty,
        (empty, empty),
        0,
        "error",
        message,
        math.nan,
        math.nan,
    )
