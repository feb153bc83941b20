"""The real-time iteration: one SQP step per control step, its QP solved by HPIPM.

One control step of the ``rti`` mode is one SQP step from the shifted previous solution
``w``:

1. The QP's data at ``w``: the Gauss-Newton Hessian ``2 J_r^T J_r`` of the cost residuals
   (plus, where enabled, the friction circle's curvature in generalised Gauss-Newton form,
   and a ridge of :data:`HESSIAN_RIDGE` that only lifts the directions the cost leaves flat),
   the cost gradient, the rows ``g(w)`` and their Jacobian.
2. HPIPM solves

       min_d  1/2 d^T H d + grad^T d
       s.t.   lbg - g(w) <= J d <= ubg - g(w),   lbx - w <= d <= ubx - w

3. The rows are evaluated at ``w + d`` for the controller's checks.

Two ways to run it, one QP: where a C compiler is found, the ``rti`` mode evaluates the QP's
dense stage blocks and calls a compiled QP solver directly (:mod:`.hpipm_layout`,
:mod:`.hpipm_qp`: one library, no per-call allocation), the interior-point method of
:mod:`.ocp_ipm` (results version 6; HPIPM before). Otherwise, and for fatrop's RTI backup
(so that the converged modes record what they did at results version 3), the data function
and CasADi's ``conic`` plugin to HPIPM form one CasADi function (:func:`_step`). CasADi's
``sqpmethod`` with ``max_iter: 1`` takes the same step but spent about twice as long around
the QP; the step is measured by ``vlm-case bench mpc``.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.codegen import CompileError, CompileMode, compiled_where_possible, load_compiled
from vlm_case.control.mpc.config import MpcConfig
from vlm_case.control.mpc.hpipm_layout import OcpLayout, StructureError, ocp_blocks
from vlm_case.control.mpc.hpipm_qp import DirectQp, load_direct_qp
from vlm_case.control.mpc.layout import NU, NX
from vlm_case.control.mpc.ocp_ipm import eliminated_controls as eliminated_controls

HESSIAN_RIDGE = 1e-6
"""Added to the Hessian's diagonal: the gap and the slacks can be flat in the cost (the gap
without a lead in the follow range), which an interior point QP solver tolerates badly."""

QP_TOLERANCE = 1e-5
"""HPIPM's exit tolerance on each of its residuals (stationarity, equality, inequality,
complementarity). With HPIPM's own defaults (1e-8 in speed mode) 770 of the 1,296 QPs of the
``bench mpc`` replay ran to the iteration cap; at 1e-5, 110 did (mean 8.8 iterations instead
of 11.7), with the same fallbacks and the same actions to 1e-4 m/s^2 on average, far inside
the error of the linearisation a real-time iteration makes anyway. A module constant, not a
configuration field: a new field would change the key of every stored run. It is the
``conic`` path's (fatrop's RTI backup, and ``rti`` without a compiler)."""

DIRECT_QP_SOLVER = "ocp_ipm"
"""The direct path's QP solver (``rti`` with a compiler): ``ocp_ipm`` (:mod:`.ocp_ipm`, results
version 6) or ``hpipm`` (HPIPM's OCP solver, as at results version 5). On the ``bench mpc``
replay (2-core machine, the two alternating): 7.17 iterations per QP against HPIPM's 6.76,
none at the iteration cap where HPIPM stopped 13 of 1,296 there, 44 us an iteration against
115 when each solves the captured QPs alone (``benchmarks/bench_qp.py``), and the
controller's act() p99 1.56 ms against 3.42 (design notes, "Solvers")."""

DIRECT_QP_OPTIONS = {"ocp_ipm": (1e-3, 1000.0), "hpipm": (1e-3, 100.0)}
"""Each direct solver's tolerance (on each of its four residuals) and initial barrier
parameter ``mu0``. HPIPM's (results version 5; its own ``mu0`` is 10): on the replay, against
1e-5 and 10, 6.70 iterations on average instead of 8.53, the first action within 4.5e-3 m/s^2
and 1.8e-4 rad wherever both converged. ocp_ipm's ``mu0``, the order of the slacks' linear
penalties, took the fewest iterations on the replay's 1,296 QPs (7.17 on average, against
10.35 with 100 and 8.37 with 1e4), chosen on iteration counts, not outcomes (design notes,
"Solvers", has the grid). A warm start from the previous QP's solution was measured with
HPIPM and not taken."""

QP_RESIDUALS = ("res_g_max", "res_b_max", "res_d_max", "res_m_max")


@dataclass(frozen=True)
class RtiStructure:
    """What the real-time iteration is built from (all CasADi SX over one decision vector).

    Attributes:
        decision, parameters: the NLP's ``x`` and ``p``.
        residuals: the cost's squared residuals ``r`` (cost ``sum(r^2) + linear``).
        linear_cost: the cost's linear (exact penalty) part.
        constraints: the rows ``g``.
        stage_rows: the non-dynamics rows of each stage (HPIPM's ``ng``).
        circle: the friction circle's rows and its two terms per row, or None.
        names, stages: each row's name and stage.
        lbx, ubx: the decision variables' bounds.
    """

    decision: Any
    parameters: Any
    residuals: Any
    linear_cost: Any
    constraints: Any
    stage_rows: list[int]
    circle: tuple[list[int], Any] | None
    names: tuple[str, ...]
    stages: tuple[int, ...]
    lbx: np.ndarray
    ubx: np.ndarray


def _qp_terms(config: MpcConfig, structure: RtiStructure) -> tuple[Any, ...]:
    """The QP's data at ``w`` as SX: (H, grad, g, J, lam_g), ``lam_g`` the multipliers that
    weight the circle's curvature (unused with ``rti_circle_weight_cap`` 0)."""
    w, residuals = structure.decision, structure.residuals
    multipliers = ca.SX.sym("lam_g", structure.constraints.size1())
    jacobian = ca.jacobian(residuals, w)
    hessian = 2.0 * (jacobian.T @ jacobian) + HESSIAN_RIDGE * ca.SX.eye(w.size1())
    if structure.circle is not None and config.rti_circle_weight_cap > 0.0:
        # Each circle row q_1^2 + q_2^2 - r^2 <= 0 adds 2 min(max(lambda, 0), cap) J_q^T J_q:
        # positive semi-definite, so the QP stays convex.
        rows, terms = structure.circle
        bounded = ca.fmin(ca.fmax(multipliers[rows], 0.0), config.rti_circle_weight_cap)
        weights = ca.repmat(bounded.T, 2, 1).reshape((-1, 1))
        circle_jacobian = ca.jacobian(terms, w)
        hessian += 2.0 * circle_jacobian.T @ (ca.diag(weights) @ circle_jacobian)
    gradient = 2.0 * (jacobian.T @ residuals) + ca.gradient(structure.linear_cost, w)
    constraints = structure.constraints
    return hessian, gradient, constraints, ca.jacobian(constraints, w), multipliers


def _qp_data(config: MpcConfig, structure: RtiStructure) -> ca.Function:
    """``(w, p, lam_g) -> (H, grad, g, J)``: the QP's data at ``w`` (module docstring)."""
    hessian, gradient, constraints, jacobian, multipliers = _qp_terms(config, structure)
    return ca.Function(
        "rti_qp_data",
        [structure.decision, structure.parameters, multipliers],
        [hessian, gradient, constraints, jacobian],
        ["w", "p", "lam_g"],
        ["hessian", "gradient", "g", "jacobian"],
    )


def _rows(structure: RtiStructure) -> ca.Function:
    return ca.Function(
        "rti_rows", [structure.decision, structure.parameters], [structure.constraints]
    )


def _qp_solver(config: MpcConfig, data: ca.Function, stage_rows: list[int]) -> ca.Function:
    """HPIPM over the stage structure (Riccati recursion), for the QP's sparsity."""
    n = config.horizon_steps
    sparsity = {"h": data.sparsity_out("hessian"), "a": data.sparsity_out("jacobian")}
    options: dict[str, Any] = {
        "N": n,
        "nx": [NX] * (n + 1),
        "nu": [NU] * n + [0],
        "ng": stage_rows,
        "error_on_fail": False,
        "print_problem": False,
        "hpipm": {
            "iter_max": config.qp_max_iterations,
            "mode": config.qp_mode,
            "warm_start": 1,
            **dict.fromkeys(QP_RESIDUALS, QP_TOLERANCE),
        },
    }
    return ca.conic("rti_qp", "hpipm", sparsity, options)


def _step(data: ca.Function, rows: ca.Function, qp: ca.Function) -> ca.Function:
    """One SQP step as one function: ``(w, p, bounds, multipliers) -> (w+, g(w+), lam)``."""
    n_w, n_g = data.size1_in(0), data.size1_out(2)
    w, p = ca.MX.sym("w", n_w), ca.MX.sym("p", data.size1_in(1))
    lbx, ubx = ca.MX.sym("lbx", n_w), ca.MX.sym("ubx", n_w)
    lbg, ubg = ca.MX.sym("lbg", n_g), ca.MX.sym("ubg", n_g)
    lam_x, lam_g = ca.MX.sym("lam_x", n_w), ca.MX.sym("lam_g", n_g)
    hessian, gradient, g, jacobian = data(w, p, lam_g)
    solution = qp(
        h=hessian,
        g=gradient,
        a=jacobian,
        lba=lbg - g,
        uba=ubg - g,
        lbx=lbx - w,
        ubx=ubx - w,
        lam_x0=lam_x,
        lam_a0=lam_g,
    )
    w_next = w + solution["x"]
    return ca.Function(
        "rti_step",
        [w, p, lbx, ubx, lbg, ubg, lam_x, lam_g],
        [w_next, rows(w_next, p), solution["lam_x"], solution["lam_a"]],
        ["x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"],
        ["x", "g", "lam_x", "lam_g"],
    )


class RealTimeIteration:
    """The ``rti`` mode's solver, called like a CasADi NLP solver (``x0``, ``p``, bounds,
    ``lam_x0``, ``lam_g0`` in; ``x``, ``g``, ``lam_x``, ``lam_g`` out; :meth:`stats`).

    Built by :func:`real_time_iteration`: either a QP solver called directly
    (:mod:`.hpipm_qp`, compiled) or the one CasADi function of :func:`_step`; ``compiled``
    says whether the QP data is compiled, :attr:`direct` whether a QP solver is called
    directly, :attr:`direct_qp` which.
    """

    def __init__(self, step: ca.Function | DirectQp, compiled: bool) -> None:
        self._step = step
        self.compiled = compiled
        n_w = step.size1_in(0) if isinstance(step, ca.Function) else step.n_variables
        n_g = step.size1_in(4) if isinstance(step, ca.Function) else step.n_rows
        self._zeros = (np.zeros(n_w), np.zeros(n_g))
        self._qp_iterations = 0

    @property
    def direct_qp(self) -> DirectQp | None:
        """The compiled QP solver this step calls directly (None on the ``conic`` path)."""
        return self._step if isinstance(self._step, DirectQp) else None

    @property
    def direct(self) -> bool:
        """Whether the QP goes straight to a compiled solver (not through ``conic``)."""
        return self.direct_qp is not None

    def __call__(
        self,
        *,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """One SQP step from ``x0`` (a CasADi error raises RuntimeError, as nlpsol's do)."""
        lam_x = self._zeros[0] if lam_x0 is None else lam_x0
        lam_g = self._zeros[1] if lam_g0 is None else lam_g0
        if isinstance(self._step, DirectQp):
            step, lam_x, lam_g, _, self._qp_iterations = self._step.qp(
                x0, p, lbx, ubx, lbg, ubg, lam_g
            )
            w_next = x0 + step
            return {"x": w_next, "g": self._step.rows(w_next, p), "lam_x": lam_x, "lam_g": lam_g}
        outputs = self._step(x0, p, lbx, ubx, lbg, ubg, lam_x, lam_g)
        names = ("x", "g", "lam_x", "lam_g")
        return {name: np.asarray(value).ravel() for name, value in zip(names, outputs, strict=True)}

    def stats(self) -> dict[str, Any]:
        """What nlpsol's stats would say of one step (the QP's status is not reported: the
        controller judges the step by its rows at the new iterate)."""
        return {
            "success": False,
            "iter_count": 1,
            "return_status": "rti step",
            "qp_iterations": self._qp_iterations,
        }


def real_time_iteration(
    config: MpcConfig, structure: RtiStructure, direct: bool = True
) -> RealTimeIteration:
    """The ``rti`` solver for one problem: :data:`DIRECT_QP_SOLVER` called directly
    (``direct``, where it can be compiled), else CasADi's ``conic`` interface with the QP data
    compiled where it can be."""
    if direct and config.compile_mode is not CompileMode.INTERPRETED:
        try:
            return RealTimeIteration(_direct(config, structure), compiled=True)
        except (CompileError, StructureError) as error:
            if config.compile_mode is CompileMode.COMPILED:
                raise
            warnings.warn(
                f"the MPC's QP goes through CasADi's conic interface (slower): {error}",
                stacklevel=2,
            )
    functions = (_qp_data(config, structure), _rows(structure))
    (data, rows), compiled = compiled_where_possible(
        lambda: _compiled(*functions), functions, config.compile_mode, "MPC"
    )
    qp = _qp_solver(config, data, structure.stage_rows)
    return RealTimeIteration(_step(data, rows, qp), compiled)


def _direct(config: MpcConfig, structure: RtiStructure) -> DirectQp:
    """The QP's stage blocks and its solver compiled into one library (:mod:`.hpipm_qp`)."""
    terms = _qp_terms(config, structure)
    bounds = (structure.lbx, structure.ubx)
    layout = OcpLayout.of(
        config.horizon_steps, structure.names, structure.stages, bounds, terms[3], terms[0]
    )
    blocks = ocp_blocks(layout, terms, structure.decision, structure.parameters)
    solver = DIRECT_QP_SOLVER
    options = (config.qp_mode, config.qp_max_iterations, *DIRECT_QP_OPTIONS[solver])
    eliminated = eliminated_controls(layout, terms[3], terms[0]) if solver == "ocp_ipm" else None
    return load_direct_qp(layout, blocks, _rows(structure), options, eliminated)


def _compiled(data: ca.Function, rows: ca.Function) -> tuple[ca.Function, ca.Function]:
    """The QP-data and row functions compiled to C (cached; see vlm_case.codegen)."""

    def generate(folder: Path) -> Path:
        generator = ca.CodeGenerator("rti_qp.c", {"with_header": False})
        generator.add(data)
        generator.add(rows)
        generator.generate(f"{folder}{os.sep}")
        return folder / "rti_qp.c"

    def load(library: Path) -> tuple[ca.Function, ca.Function]:
        return ca.external(data.name(), str(library)), ca.external(rows.name(), str(library))

    return load_compiled(generate, "mpc", load, ("-O2",), "compiling the MPC's QP data")
