"""How the MPC's NLP is solved to convergence: each converging mode's options, and the
compiled NLP functions (the real-time iteration is built in :mod:`.rti`).

* ``fatrop``: structure-exploiting interior point, iteration-capped (the converged mode).
* ``ipopt``: the reference, warm-started with primal and dual values; its iterations and its
  wall time are capped.

The NLP's functions are compiled to C once per problem structure and cached on disk
(:mod:`vlm_case.codegen`); without a compiler the solver runs in CasADi's interpreter.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import casadi as ca

from vlm_case.codegen import CompileMode, compiled_where_possible, load_compiled
from vlm_case.control.mpc.config import MpcConfig, SolverKind


def make_solver(
    nlp: dict[str, Any], plugin: str, options: dict[str, Any], mode: CompileMode
) -> tuple[ca.Function, bool]:
    """The NLP solver, over compiled functions where possible; and whether it is compiled."""
    solver = ca.nlpsol("case_mpc", plugin, nlp, options)
    return compiled_where_possible(lambda: _compiled(solver, plugin, options), solver, mode, "MPC")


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


def solver_options(config: MpcConfig, equality: list[bool]) -> tuple[str, dict[str, Any]]:
    """The CasADi plugin and its options for a converging solver (fatrop or IPOPT)."""
    if config.solver is SolverKind.FATROP:
        return "fatrop", _fatrop_options(config, equality)
    if config.solver is SolverKind.IPOPT:
        return "ipopt", _ipopt_options(config)
    raise ValueError(f"{config.solver} is not solved through nlpsol (see control.mpc.rti)")


def _compiled(solver: ca.Function, plugin: str, options: dict[str, Any]) -> ca.Function:
    """The same solver over its NLP functions compiled to C (cached; see vlm_case.codegen)."""

    def generate(folder: Path) -> Path:
        generator = ca.CodeGenerator("mpc_nlp.c", {"with_header": False})
        generator.add(solver.oracle())
        for name in solver.get_function():
            generator.add(solver.get_function(name))
        generator.generate(f"{folder}{os.sep}")
        return folder / "mpc_nlp.c"

    loaded = {key: value for key, value in options.items() if key != "expand"}

    def load(library: Path) -> ca.Function:
        return ca.nlpsol(solver.name(), plugin, str(library), loaded)

    return load_compiled(generate, "mpc", load, ("-O1",), "compiling the MPC's NLP functions")
