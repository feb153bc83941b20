"""How the MPC's NLP is solved: each solver mode's options, and the compiled NLP functions.

* ``fatrop`` (default): structure-exploiting interior point, iteration-capped.
* ``rti``: one SQP step per control step with a (generalised) Gauss-Newton Hessian, its QP
  solved by HPIPM with the stage structure spelled out.
* ``ipopt``: the reference, warm-started with primal and dual values; its iterations and its
  wall time are capped.

The NLP's functions are compiled to C once per problem structure and cached on disk
(:mod:`vlm_case.codegen`); without a compiler the solver runs in CasADi's interpreter.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import Any

import casadi as ca

from vlm_case.codegen import CompileError, CompileMode, load_compiled
from vlm_case.control.mpc.config import MpcConfig, SolverKind
from vlm_case.control.mpc.layout import NU, NX


def make_solver(
    nlp: dict[str, Any], plugin: str, options: dict[str, Any], mode: CompileMode
) -> tuple[ca.Function, bool]:
    """The NLP solver, over compiled functions where possible; and whether it is compiled."""
    solver = ca.nlpsol("case_mpc", plugin, nlp, options)
    if mode is CompileMode.INTERPRETED:
        return solver, False
    try:
        return _compiled(solver, plugin, options), True
    except CompileError as error:
        if mode is CompileMode.COMPILED:
            raise
        warnings.warn(f"MPC runs interpreted (slower): {error}", stacklevel=3)
        return solver, False


def _fatrop_options(config: MpcConfig, equality: list[bool]) -> dict[str, Any]:
    """fatrop: the stage structure detected from the rows (``equality`` marks the dynamics)."""
    return {
        "expand": True,
        "structure_detection": "auto",
        "equality": equality,
        "print_time": False,
        "calc_lam_p": False,
        "fatrop": {
            "print_level": 0,
            "max_iter": config.max_iterations,
            "tol": config.tolerance,
            "mu_init": config.mu_init,
        },
    }


def _gauss_newton_hessian(
    config: MpcConfig, residual: Any, circle: tuple[list[int], Any] | None, nlp: dict[str, Any]
) -> ca.Function:
    """The RTI QP's Hessian: 2 J_r^T J_r of the cost residuals (positive semi-definite), plus
    the friction circle's curvature in generalised Gauss-Newton form where it is enabled."""
    decision = nlp["x"]
    jacobian = ca.jacobian(residual, decision)
    objective_weight = ca.SX.sym("lam_f")
    multipliers = ca.SX.sym("lam_g", nlp["g"].size1())
    hessian = 2.0 * objective_weight * (jacobian.T @ jacobian)
    if circle is not None and config.rti_circle_weight_cap > 0.0:
        # Generalised Gauss-Newton on the circle rows q_1^2 + q_2^2 - r^2 <= 0: each adds
        # 2 max(lambda, 0) J_q^T J_q, positive semi-definite, so the QP stays convex.
        rows, terms = circle
        bounded = ca.fmin(ca.fmax(multipliers[rows], 0.0), config.rti_circle_weight_cap)
        weights = ca.repmat(bounded.T, 2, 1).reshape((-1, 1))
        circle_jacobian = ca.jacobian(terms, decision)
        hessian += 2.0 * circle_jacobian.T @ (ca.diag(weights) @ circle_jacobian)
    return ca.Function(
        "gauss_newton",
        [decision, nlp["p"], objective_weight, multipliers],
        [hessian],
        ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )


def _rti_options(
    config: MpcConfig,
    stage_rows: list[int],
    residual: Any,
    circle: tuple[list[int], Any] | None,
    nlp: dict[str, Any],
) -> dict[str, Any]:
    """Real-time iteration: one SQP step per control step from the shifted previous solution;
    HPIPM's Riccati-based interior point solves the Gauss-Newton QP, with the stage
    structure spelled out."""
    n = config.horizon_steps
    return {
        "hess_lag": _gauss_newton_hessian(config, residual, circle, nlp),
        "expand": True,
        "qpsol": "hpipm",
        "max_iter": 1,
        "print_header": False,
        "print_iteration": False,
        "print_status": False,
        "print_time": False,
        "calc_lam_p": False,
        "error_on_fail": False,
        "convexify_strategy": "regularize",
        "convexify_margin": 1e-6,  # only lifts the singular directions of J^T J
        "qpsol_options": {
            "N": n,
            "nx": [NX] * (n + 1),
            "nu": [NU] * n + [0],
            "ng": stage_rows,
            "error_on_fail": False,
            "hpipm": {
                "iter_max": config.qp_max_iterations,
                "mode": config.qp_mode,
                "warm_start": 1,
            },
        },
    }


def _ipopt_options(config: MpcConfig) -> dict[str, Any]:
    """IPOPT, the converged reference: primal and dual warm start, a wall-time cap."""
    return {
        "expand": True,
        "print_time": False,
        "calc_lam_p": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "max_iter": config.max_iterations,
            "max_wall_time": config.solve_time_limit_s,
            "tol": config.tolerance,
            "mu_init": config.mu_init,
            "warm_start_init_point": "yes",
            "warm_start_bound_push": 1e-6,
            "warm_start_mult_bound_push": 1e-6,
        },
    }


def solver_options(
    config: MpcConfig,
    equality: list[bool],
    stage_rows: list[int],
    residual: Any,
    circle: tuple[list[int], Any] | None,
    nlp: dict[str, Any],
) -> tuple[str, dict[str, Any]]:
    """The CasADi plugin and its options for the configured solver."""
    if config.solver is SolverKind.FATROP:
        return "fatrop", _fatrop_options(config, equality)
    if config.solver is SolverKind.RTI:
        return "sqpmethod", _rti_options(config, stage_rows, residual, circle, nlp)
    return "ipopt", _ipopt_options(config)


def _compiled(solver: ca.Function, plugin: str, options: dict[str, Any]) -> ca.Function:
    """The same solver over its NLP functions compiled to C (cached; see vlm_case.codegen)."""
    hessian = options.get("hess_lag")

    def generate(folder: Path) -> Path:
        generator = ca.CodeGenerator("mpc_nlp.c", {"with_header": False})
        generator.add(solver.oracle())
        for name in solver.get_function():  # a user Hessian is among them, under its name
            generator.add(solver.get_function(name))
        generator.generate(f"{folder}{os.sep}")
        return folder / "mpc_nlp.c"

    loaded = {key: value for key, value in options.items() if key != "expand"}

    def load(library: Path) -> ca.Function:
        if hessian is not None:
            loaded["hess_lag"] = ca.external(hessian.name(), str(library))
        return ca.nlpsol(solver.name(), plugin, str(library), loaded)

    return load_compiled(generate, "mpc", load, ("-O1",), "compiling the MPC's NLP functions")
