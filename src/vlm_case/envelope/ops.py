"""The few elementary operations the envelope formulas use, over NumPy or CasADi.

Each envelope formula is written once, against the :class:`MathOps` protocol, and evaluated
either on NumPy arrays (the monitor, the safety filter, tests) or on CasADi symbols (the MPC).
The CasADi twin is therefore the same expression by construction; ``tests/envelope`` checks
that both backends agree to 1e-9 on random states.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class MathOps(Protocol):
    """Elementwise maths shared by NumPy arrays and CasADi expressions."""

    def sqrt(self, x: Any) -> Any: ...
    def sin(self, x: Any) -> Any: ...
    def cos(self, x: Any) -> Any: ...
    def tan(self, x: Any) -> Any: ...
    def fabs(self, x: Any) -> Any: ...
    def fmax(self, x: Any, y: Any) -> Any: ...
    def fmin(self, x: Any, y: Any) -> Any: ...
    def power(self, x: Any, exponent: float) -> Any: ...


class NumpyOps:
    """:class:`MathOps` on NumPy arrays (and Python floats)."""

    def sqrt(self, x: Any) -> Any:
        return np.sqrt(x)

    def sin(self, x: Any) -> Any:
        return np.sin(x)

    def cos(self, x: Any) -> Any:
        return np.cos(x)

    def tan(self, x: Any) -> Any:
        return np.tan(x)

    def fabs(self, x: Any) -> Any:
        return np.abs(x)

    def fmax(self, x: Any, y: Any) -> Any:
        return np.maximum(x, y)

    def fmin(self, x: Any, y: Any) -> Any:
        return np.minimum(x, y)

    def power(self, x: Any, exponent: float) -> Any:
        return np.power(x, exponent)


NUMPY = NumpyOps()
"""The NumPy backend, the default of every envelope formula."""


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
