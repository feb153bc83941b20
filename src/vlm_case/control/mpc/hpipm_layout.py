"""Where the real-time iteration's QP sits stage by stage, and its dense stage blocks.

HPIPM solves optimal-control QPs stage by stage (a Riccati recursion). The MPC's NLP is written
stage by stage (:mod:`.stages`), so its QP at an iterate ``w`` has that structure:

1. :class:`OcpLayout` reads, once per problem, where each stage's states, controls and rows sit
   in the NLP (from the row names the program writes) and checks that the program has the
   stage structure a Riccati solver needs: the cost Hessian block-diagonal per stage, each
   row touching only its own stage, each dynamics row ``+-(f(x_k, u_k) - x_{k+1})``.
2. :func:`ocp_blocks` is one CasADi function that returns every stage's dense blocks (A, B, b,
   Q, S, R, q, r, the boxes, C, D and the row bounds) of the QP at ``w``; the sparse-to-dense
   cut happens symbolically, so the compiled code only evaluates nonzeros. The initial
   state's step, fixed by its rows, is folded into stage 0 (HPIPM's stage 0 has no state), so
   it holds exactly even when HPIPM stops at its iteration cap.

:mod:`.hpipm_qp` compiles the blocks with the C call into HPIPM.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.control.mpc.layout import NU, NX


class StructureError(ValueError):
    """The program does not have the stage structure HPIPM's OCP solver needs."""


def _stage_of(names: tuple[str, ...], stages: tuple[int, ...], prefix: str, k: int) -> list[int]:
    return [
        i
        for i, (name, stage) in enumerate(zip(names, stages, strict=True))
        if stage == k and name.startswith(prefix)
    ]


@dataclass(frozen=True)
class OcpLayout:
    """Where HPIPM's stage quantities sit in the NLP's decision vector and rows.

    Attributes:
        horizon: N.
        x_index: decision-vector indices of x_k (k = 0 .. N).
        u_index: decision-vector indices of u_k (k < N).
        box_u: per stage, the positions within those controls that have a finite bound.
        box_x: per stage k >= 1, the positions within x_k that have a finite bound (x_0 is
            the initial state: HPIPM's stage 0 has no state).
        rows: per stage, its general rows (neither dynamics nor initial state).
        dynamics: per stage k < N, the rows of x_{k+1}'s components, in order.
        initial: the initial-state rows, in the order of x_0's components.
        dynamics_sign, initial_sign: the sign of x_{k+1} in the dynamics rows and of x_0 in
            the initial-state rows.
    """

    horizon: int
    x_index: tuple[np.ndarray, ...]
    u_index: tuple[np.ndarray, ...]
    box_u: tuple[np.ndarray, ...]
    box_x: tuple[np.ndarray, ...]
    rows: tuple[np.ndarray, ...]
    dynamics: tuple[np.ndarray, ...]
    initial: np.ndarray
    dynamics_sign: float
    initial_sign: float

    @classmethod
    def of(
        cls,
        horizon: int,
        names: tuple[str, ...],
        stages: tuple[int, ...],
        bounds: tuple[np.ndarray, np.ndarray],
        jacobian: Any,
        hessian: Any,
    ) -> OcpLayout:
        """The layout of a program written by :mod:`.stages`.

        Args:
            horizon: N.
            names, stages: each row's name and stage.
            bounds: lbx, ubx.
            jacobian, hessian: the QP's Jacobian of g and Hessian by w, as SX.
        """
        n, stride = horizon, NX + NU
        lbx, ubx = bounds
        x_index = tuple(np.arange(NX) + k * stride for k in range(n + 1))
        dynamics = tuple(np.array(_stage_of(names, stages, "dyn", k)) for k in range(n))
        initial = np.array(_stage_of(names, stages, "init", 0))
        rows = tuple(
            np.array(
                [
                    i
                    for i, (name, stage) in enumerate(zip(names, stages, strict=True))
                    if stage == k and not name.startswith(("dyn", "init"))
                ],
                dtype=np.intp,
            )
            for k in range(n + 1)
        )
        if len(initial) != NX or any(len(d) != NX for d in dynamics):
            raise StructureError("expected NX dynamics rows per stage and NX initial-state rows")
        u_index = tuple(np.arange(NU) + k * stride + NX for k in range(n))
        finite_x = np.isfinite(lbx) | np.isfinite(ubx)
        box_u = tuple(np.flatnonzero(finite_x[u]) for u in u_index)
        box_x = tuple(
            np.flatnonzero(finite_x[x]) if k else np.arange(0) for k, x in enumerate(x_index)
        )
        layout = cls(
            n,
            x_index,
            u_index,
            box_u,
            box_x,
            rows,
            dynamics,
            initial,
            _identity_sign(jacobian[dynamics[0].tolist(), x_index[1].tolist()], "dynamics"),
            _identity_sign(jacobian[initial.tolist(), x_index[0].tolist()], "initial state"),
        )
        layout.check(jacobian, hessian)
        return layout

    def stage_variables(self, k: int) -> np.ndarray:
        """x_k then u_k (x_N alone): the variables stage k's rows may touch."""
        if k < self.horizon:
            return np.concatenate([self.x_index[k], self.u_index[k]])
        return self.x_index[k]

    def check(self, jacobian: Any, hessian: Any) -> None:
        """Raise :class:`StructureError` where a row or the Hessian leaves its stage."""
        columns_of = columns_by_row(jacobian.sparsity())
        for k in range(self.horizon + 1):
            own = set(self.stage_variables(k).tolist())
            for i in self.rows[k].tolist() + (self.initial.tolist() if k == 0 else []):
                if not columns_of[i] <= own:
                    raise StructureError(f"row {i} of stage {k} touches another stage")
            if k < self.horizon:
                allowed = own | set(self.x_index[k + 1].tolist())
                for k_row, i in enumerate(self.dynamics[k].tolist()):
                    if not columns_of[i] <= allowed:
                        raise StructureError(f"dynamics row {k_row} of stage {k} leaves it")
        stage = np.empty(hessian.size1(), dtype=np.intp)
        for k in range(self.horizon + 1):
            stage[self.stage_variables(k)] = k
        rows, columns = hessian.sparsity().get_triplet()
        if np.any(stage[np.asarray(rows)] != stage[np.asarray(columns)]):
            raise StructureError("the Hessian couples two stages")

    def dimensions(self) -> dict[str, list[int]]:
        """HPIPM's per-stage sizes."""
        n = self.horizon
        return {
            "nx": [0] + [NX] * n,
            "nu": [len(u) for u in self.u_index] + [0],
            "nbx": [0] + [len(b) for b in self.box_x[1:]],
            "nbu": [len(b) for b in self.box_u] + [0],
            "ng": [len(r) for r in self.rows],
        }


def columns_by_row(sparsity: Any) -> list[set[int]]:
    rows, columns = sparsity.get_triplet()
    found: list[set[int]] = [set() for _ in range(sparsity.size1())]
    for row, column in zip(rows, columns, strict=True):
        found[row].add(column)
    return found


def _identity_sign(block: Any, what: str) -> float:
    """+1 or -1 where ``block`` is that multiple of the identity (else StructureError)."""
    if block.is_constant():
        dense = np.asarray(ca.DM(ca.evalf(block)))
        for sign in (1.0, -1.0):
            if np.array_equal(dense, sign * np.eye(dense.shape[0])):
                return sign
    raise StructureError(f"the {what} rows are not +-identity in the next state")


def ocp_blocks(
    layout: OcpLayout, qp: tuple[Any, Any, Any, Any, Any], w: Any, p: Any
) -> ca.Function:
    """``(w, p, lbx, ubx, lbg, ubg, lam_g) -> blocks``: every stage's dense blocks, in the
    order ``hpipm_qp.c`` reads them (its header comment), for the QP of the step from ``w``.

    ``qp`` is the QP data as SX over ``w``, ``p`` and ``lam_g``: Hessian, gradient, rows,
    Jacobian, and the symbol ``lam_g`` (the Hessian may depend on it).
    """
    hessian, gradient, g, jacobian, multipliers = qp
    n_w, n_g = w.size1(), g.size1()
    lbx, ubx = ca.SX.sym("lbx", n_w), ca.SX.sym("ubx", n_w)
    lbg, ubg = ca.SX.sym("lbg", n_g), ca.SX.sym("ubg", n_g)
    parts: list[Any] = []

    def add(*pieces: Any) -> None:
        parts.extend(ca.vec(ca.densify(piece)) for piece in pieces)

    s_dyn, s_init = layout.dynamics_sign, layout.initial_sign
    # The initial state is fixed: its step (s dx_0 = lbg - g on the initial rows) is known
    # exactly and folds into stage 0, which HPIPM then sees without a state (nx_0 = 0).
    initial = layout.initial.tolist()
    x_0 = layout.x_index[0].tolist()
    dx_0 = s_init * (lbg[initial] - g[initial])
    for k in range(layout.horizon + 1):
        xs = layout.x_index[k].tolist() if k else []
        us = layout.u_index[k].tolist() if k < layout.horizon else []
        if k < layout.horizon:
            # s dx' + J_x dx + J_u du = lbg - g  =>  dx' = -s J_x dx - s J_u du + s (lbg - g)
            dyn = layout.dynamics[k].tolist()
            b = s_dyn * (lbg[dyn] - g[dyn])
            if k == 0:
                b -= s_dyn * (jacobian[dyn, x_0] @ dx_0)
            add(-s_dyn * jacobian[dyn, xs], -s_dyn * jacobian[dyn, us], b)
        r = gradient[us] + (hessian[us, x_0] @ dx_0 if k == 0 else 0.0)
        add(hessian[xs, xs], hessian[us, xs], hessian[us, us], gradient[xs], r)
        if k:
            boxed = layout.x_index[k][layout.box_x[k]].tolist()
            add(lbx[boxed] - w[boxed], ubx[boxed] - w[boxed])
        if k < layout.horizon:
            boxed = layout.u_index[k][layout.box_u[k]].tolist()
            add(lbx[boxed] - w[boxed], ubx[boxed] - w[boxed])
        rows = layout.rows[k].tolist()
        if rows:
            moved = jacobian[rows, x_0] @ dx_0 if k == 0 else 0.0
            lower, upper = lbg[rows] - g[rows] - moved, ubg[rows] - g[rows] - moved
            add(jacobian[rows, xs], jacobian[rows, us], lower, upper)
    # After the blocks (hpipm_qp.c does not read them): dx_0, and what recovers the initial
    # rows' multipliers from x_0's stationarity: H_00 dx_0 + grad_0, H_u0, J_dyn0, J_rows0.
    u_0, dyn_0, rows_0 = (
        layout.u_index[0].tolist(),
        layout.dynamics[0].tolist(),
        layout.rows[0].tolist(),
    )
    add(
        dx_0,
        hessian[x_0, x_0] @ dx_0 + gradient[x_0],
        hessian[u_0, x_0],
        jacobian[dyn_0, x_0],
        jacobian[rows_0, x_0],
    )
    return ca.Function(
        "rti_ocp_blocks",
        [w, p, lbx, ubx, lbg, ubg, multipliers],
        [ca.vertcat(*parts)],
        ["w", "p", "lbx", "ubx", "lbg", "ubg", "lam_g"],
        ["blocks"],
    )
