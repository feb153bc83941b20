"""The CasADi backend of :mod:`vlm_case.ops` (importing it loads CasADi)."""

from __future__ import annotations

import casadi as ca

from vlm_case.ops import MathOps

CASADI = MathOps(ca.sqrt, ca.sin, ca.cos, ca.tan, ca.atan, ca.fabs, ca.fmax, ca.fmin, ca.power)
"""The CasADi backend: the same formulas on symbols (the MPC's rows, the plant's equations)."""
