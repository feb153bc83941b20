"""The real-time iteration's own QP solver (``ocp_ipm.c``, beside this file): what it is told.

``ocp_ipm.c`` is a Mehrotra predictor-corrector interior-point method with one Riccati
factorisation per iteration, for the QP :mod:`.hpipm_qp` otherwise hands to HPIPM, read from
the same stage blocks. It is cheaper on the MPC's QP because of the slacks: six of a stage's
eight controls are slack variables that enter no dynamics, couple to nothing in the Hessian
and each sit in one row, so each is eliminated from the Newton system (its row's barrier
weight reduced accordingly) and the recursion runs over the two commands alone.

This module finds those controls from the QP's sparsity, once per problem
(:func:`eliminated_controls`), and the sizes the C file is compiled for (:func:`solver_sizes`;
fixed sizes let the compiler unroll the small dense products). A test checks that eliminating
the slacks leaves the solver's step as it is with all controls kept.
"""

from __future__ import annotations

from typing import Any

from vlm_case.control.mpc.hpipm_layout import OcpLayout, StructureError, columns_by_row

KEPT = -2
"""A control that stays in the Riccati recursion."""


def eliminated_controls(layout: OcpLayout, jacobian: Any, hessian: Any) -> list[int]:
    """For every control of every stage (concatenated, in ``u_index`` order): :data:`KEPT`, or,
    for a control the solver eliminates, the position among its stage's general rows of the one
    row it appears in (-1 for none).

    A control is eliminated where, structurally: no dynamics row contains it, its Hessian row
    has no entry off the diagonal, and it appears in at most one of its stage's general rows,
    which no other eliminated control appears in. The MPC's slacks are such controls.
    """
    columns_of = columns_by_row(jacobian.sparsity())
    h_rows, h_columns = hessian.sparsity().get_triplet()
    coupled = {int(r) for r, c in zip(h_rows, h_columns, strict=True) if r != c}
    result: list[int] = []
    for k in range(layout.horizon):
        in_dynamics = set().union(*(columns_of[i] for i in layout.dynamics[k].tolist()))
        rows = layout.rows[k].tolist()
        candidates: dict[int, int] = {}
        for control in layout.u_index[k].tolist():
            if control in in_dynamics or control in coupled:
                continue
            found = [position for position, i in enumerate(rows) if control in columns_of[i]]
            if len(found) <= 1:
                candidates[control] = found[0] if found else -1
        shared = [row for row in candidates.values() if row >= 0]
        for control, row in list(candidates.items()):
            if row >= 0 and shared.count(row) > 1:
                del candidates[control]
        result += [candidates.get(control, KEPT) for control in layout.u_index[k].tolist()]
    return result


def solver_sizes(layout: OcpLayout, eliminated: list[int]) -> tuple[int, int, int]:
    """(states, controls, controls kept) per stage, the sizes ``ocp_ipm.c`` is compiled for.

    Raises:
        StructureError: ``eliminated`` is not one entry per control, or the stages differ in
            these sizes (the first stage has no state and the last no control, as
            :meth:`OcpLayout.dimensions` has it).
    """
    dims = layout.dimensions()
    if len(eliminated) != sum(dims["nu"]):
        raise StructureError(
            f"ocp_ipm needs one entry per control ({sum(dims['nu'])}), not {len(eliminated)}"
        )
    kept, start = [], 0
    for nu in dims["nu"][:-1]:
        kept.append(sum(1 for entry in eliminated[start : start + nu] if entry == KEPT))
        start += nu
    sizes = set(zip(dims["nx"][1:], dims["nu"][:-1], kept, strict=True))
    if len(sizes) != 1:
        raise StructureError(f"ocp_ipm needs the same sizes in every stage, not {sorted(sizes)}")
    return sizes.pop()
