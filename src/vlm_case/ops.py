"""The few elementary operations the physics formulas use, over NumPy or CasADi.

A formula that both a NumPy caller and a CasADi caller need (the envelope's rows, the tyre's
magic formula, slips and loads) is written once, against the :class:`MathOps` table of
operations, and evaluated on NumPy arrays (the envelope monitor, the safety filter, tests),
on plain floats (the friction estimate's sensor reading) or on CasADi symbols (the MPC, the
plant): :data:`NUMPY` and :data:`FLOATS` here, ``CASADI`` in :mod:`vlm_case.casadi_ops` (kept
apart so that NumPy callers never load CasADi). The CasADi twin is therefore the same
expression by construction; ``tests/envelope`` checks that both backends agree to 1e-9 on
random states.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True)
class MathOps:
    """Elementwise maths shared by NumPy arrays and CasADi expressions."""

    sqrt: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    tan: Callable[[Any], Any]
    atan: Callable[[Any], Any]
    fabs: Callable[[Any], Any]
    fmax: Callable[[Any, Any], Any]
    fmin: Callable[[Any, Any], Any]
    power: Callable[[Any, float], Any]


NUMPY = MathOps(
    np.sqrt, np.sin, np.cos, np.tan, np.arctan, np.abs, np.maximum, np.minimum, np.power
)
"""The NumPy backend, the default of every shared formula."""

FLOATS = MathOps(math.sqrt, math.sin, math.cos, math.tan, math.atan, abs, max, min, math.pow)
"""Plain Python floats (one scalar at a time, as a sensor reading is: no array overhead)."""


def smooth_max(ops: MathOps, x: Any, y: Any, width: float) -> Any:
    """max(x, y), or its smooth upper bound 0.5 (x + y + sqrt((x - y)^2 + width^2))."""
    if width == 0.0:
        return ops.fmax(x, y)
    return 0.5 * (x + y + ops.sqrt((x - y) ** 2 + width**2))


def smooth_min(ops: MathOps, x: Any, y: Any, width: float) -> Any:
    """min(x, y), or its smooth lower bound 0.5 (x + y - sqrt((x - y)^2 + width^2))."""
    if width == 0.0:
        return ops.fmin(x, y)
    return 0.5 * (x + y - ops.sqrt((x - y) ** 2 + width**2))


def smooth_abs(ops: MathOps, x: Any, width: float) -> Any:
    """|x|, or its smooth upper bound sqrt(x^2 + width^2)."""
    if width == 0.0:
        return ops.fabs(x)
    return ops.sqrt(x**2 + width**2)
