"""The stage structure HPIPM's OCP solver needs, read from a program's rows and checked."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
import pytest

from vlm_case.control.mpc.hpipm_layout import OcpLayout, StructureError
from vlm_case.control.mpc.layout import NU, NX


def _program(row: Any = None, coupling: float = 0.0, next_scale: float = 1.0) -> OcpLayout:
    """A one-stage program written like :mod:`vlm_case.control.mpc.stages` (dynamics rows
    f - x_1, the initial state, one general row), with what a test breaks in it."""
    x0, u0, x1 = ca.SX.sym("x0", NX), ca.SX.sym("u0", NU), ca.SX.sym("x1", NX)
    w = ca.vertcat(x0, u0, x1)
    dynamics = [x0[i] + 0.1 * u0[i % 2] - next_scale * x1[i] for i in range(NX)]
    initial = [x0[i] - 1.0 for i in range(NX)]
    general = [u0[0] - x0[2] if row is None else row(x0, u0, x1)]
    g = ca.vertcat(*dynamics, *initial, *general)
    names = tuple([f"dyn0_{i}" for i in range(NX)] + [f"init_{i}" for i in range(NX)] + ["jerk0"])
    stages = tuple([0] * len(names))
    cost = ca.sumsqr(w) + coupling * x0[0] * x1[0]
    hessian = ca.hessian(cost, w)[0]
    lbx = np.full(w.size1(), -np.inf)
    ubx = np.full(w.size1(), np.inf)
    lbx[NX : NX + 2], ubx[NX : NX + 2] = -1.0, 1.0
    return OcpLayout.of(1, names, stages, (lbx, ubx), ca.jacobian(g, w), hessian)


def test_a_stage_wise_program_gives_hpipm_its_dimensions() -> None:
    layout = _program()
    assert layout.dimensions() == {
        "nx": [0, NX],  # the initial state is folded into stage 0
        "nu": [NU, 0],
        "nbx": [0, 0],
        "nbu": [2, 0],  # only the bounded controls are boxes
        "ng": [1, 0],
    }
    assert (layout.dynamics_sign, layout.initial_sign) == (-1.0, 1.0)
    np.testing.assert_array_equal(layout.box_u[0], [0, 1])


def test_a_row_that_reaches_into_the_next_stage_is_refused() -> None:
    with pytest.raises(StructureError, match="touches another stage"):
        _program(row=lambda _x0, u0, x1: u0[0] - x1[2])


def test_a_cost_that_couples_two_stages_is_refused() -> None:
    with pytest.raises(StructureError, match="couples two stages"):
        _program(coupling=1.0)


def test_dynamics_that_are_not_explicit_in_the_next_state_are_refused() -> None:
    with pytest.raises(StructureError, match="identity"):
        _program(next_scale=2.0)
