"""Which controls the interior-point solver of ``ocp_ipm.c`` eliminates, and that eliminating
them leaves its step unchanged."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import pytest

from vlm_case.control.mpc.hpipm_layout import OcpLayout, StructureError
from vlm_case.control.mpc.layout import NU, NX
from vlm_case.control.mpc.ocp_ipm import KEPT, eliminated_controls, solver_sizes


def _direct_mpc() -> tuple[Any, Any]:
    """A CASE-MPC in the rti mode and the compiled QP solver it calls (skips without one)."""
    from vlm_case.control.mpc import rti
    from vlm_case.control.mpc.config import MpcConfig, SolverKind
    from vlm_case.control.mpc.variants import make_mpc

    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI))
    solver = controller._problem.solver
    assert isinstance(solver, rti.RealTimeIteration)
    if solver.direct_qp is None:
        pytest.skip("no C compiler: the rti mode goes through conic")
    return controller, solver.direct_qp


def _one_stage(rows: Callable[[Any, Any], list[Any]], coupling: Any = 0.0) -> tuple[Any, ...]:
    """A one-stage program like :mod:`vlm_case.control.mpc.stages` writes (the dynamics use
    the first two controls only), with the given general rows and a cost term added."""
    x0, u0, x1 = ca.SX.sym("x0", NX), ca.SX.sym("u0", NU), ca.SX.sym("x1", NX)
    w = ca.vertcat(x0, u0, x1)
    dynamics = [x0[i] + 0.1 * u0[i % 2] - x1[i] for i in range(NX)]
    initial = [x0[i] - 1.0 for i in range(NX)]
    general = rows(x0, u0)
    g = ca.vertcat(*dynamics, *initial, *general)
    names = (
        [f"dyn0_{i}" for i in range(NX)]
        + [f"init_{i}" for i in range(NX)]
        + [f"row{i}" for i in range(len(general))]
    )
    cost = ca.sumsqr(w) + coupling(u0) if callable(coupling) else ca.sumsqr(w)
    hessian = ca.hessian(cost, w)[0]
    jacobian = ca.jacobian(g, w)
    lbx, ubx = np.full(w.size1(), -np.inf), np.full(w.size1(), np.inf)
    layout = OcpLayout.of(1, tuple(names), (0,) * len(names), (lbx, ubx), jacobian, hessian)
    return layout, jacobian, hessian


def test_a_control_is_eliminated_only_where_it_sits_in_one_row_of_its_own() -> None:
    layout, jacobian, hessian = _one_stage(
        lambda x0, u0: [
            u0[2] - x0[0],  # control 2 alone: eliminated, row 0
            u0[3] + u0[4] - x0[1],  # 3 and 4 share a row: both kept
            u0[5] - x0[2],  # 5 in two rows: kept
            u0[5] + x0[3],
        ],
        coupling=lambda u0: u0[7] * u0[0],  # 7 coupled to 0 in the Hessian: kept
    )
    # 0 and 1 enter the dynamics; 6 enters no row at all (-1)
    expected = [KEPT, KEPT, 0, KEPT, KEPT, KEPT, -1, KEPT]
    assert eliminated_controls(layout, jacobian, hessian) == expected
    assert solver_sizes(layout, expected) == (NX, NU, 6)


def test_sizes_that_the_compiled_solver_cannot_take_are_refused() -> None:
    layout, jacobian, hessian = _one_stage(lambda x0, u0: [u0[2] - x0[0]])
    eliminated = eliminated_controls(layout, jacobian, hessian)
    with pytest.raises(StructureError, match="one entry per control"):
        solver_sizes(layout, eliminated[:-1])


def test_the_mpcs_slacks_are_eliminated_and_its_two_commands_kept() -> None:
    from vlm_case.control.mpc import rti
    from vlm_case.control.mpc.config import MpcConfig, SolverKind
    from vlm_case.control.mpc.problem import build_problem
    from vlm_case.control.mpc.variants import make_mpc

    found: list[list[int]] = []
    real = rti.eliminated_controls

    def spy(*args: Any) -> list[int]:
        found.append(real(*args))
        return found[-1]

    # The controller (and the problem it shares with every controller of its configuration)
    # is made before the spy goes in; the spy sees a problem of the test's own.
    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(rti, "eliminated_controls", spy)
        build_problem(controller.config, controller.envelope, True)
    if not found:
        pytest.skip("no C compiler: the rti mode goes through conic")
    per_stage = np.reshape(found[0], (controller.config.horizon_steps, NU))
    assert (per_stage[:, :2] == KEPT).all()  # acceleration and steering
    assert (per_stage[:, 2:] >= 0).all()  # every slack sits in one row of its stage


@pytest.mark.parametrize("speed_mps", [15.0, 22.0])
def test_eliminating_the_slacks_leaves_the_step_as_it_was(
    speed_mps: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The elimination is exact algebra on each Newton system (a slack's row reweighted, its
    # step recovered from the row), so the solver that keeps all eight controls in its
    # Riccati recursion takes the same interior-point steps: the same answer to rounding.
    from tests.control.test_mpc import SNOW, _observation
    from vlm_case.control.mpc import rti
    from vlm_case.control.mpc.config import MpcConfig, SolverKind
    from vlm_case.control.mpc.problem import build_problem
    from vlm_case.control.mpc.variants import make_mpc

    curve = np.full(31, 0.01)
    observation = _observation(
        speed_mps=speed_mps, lateral_offset_m=0.3, preview_curvature_1pm=curve
    )

    # Made before any patch: controllers share one problem per configuration, and a problem
    # built under the patch would serve every later test of this process.
    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI))
    x0, parameters = controller.problem_inputs(observation, SNOW)
    guess = controller._initial_guess(x0)

    def step() -> tuple[dict[str, np.ndarray], int]:
        problem = build_problem(controller.config, controller.envelope, True)
        assert isinstance(problem.solver, rti.RealTimeIteration)
        if not problem.solver.direct:
            pytest.skip("no C compiler: the rti mode goes through conic")
        bounds = {"lbx": problem.lbx, "ubx": problem.ubx, "lbg": problem.lbg, "ubg": problem.ubg}
        result = problem.solver(x0=guess, p=parameters, **bounds)
        return result, problem.solver.stats()["qp_iterations"]

    eliminated, iterations = step()
    real = rti.eliminated_controls
    monkeypatch.setattr(rti, "eliminated_controls", lambda *args: [KEPT] * len(real(*args)))
    kept, kept_iterations = step()
    assert iterations == kept_iterations
    for name in ("x", "lam_x", "lam_g"):
        scale = 1.0 + np.abs(kept[name])
        assert float(np.max(np.abs(eliminated[name] - kept[name]) / scale)) < 1e-7, name


def test_a_qp_with_a_non_finite_entry_stops_at_once_with_a_finite_answer() -> None:
    # NaN data (a parameter the domain check would have refused upstream) must not leave the
    # C solver with NaN iterates: it stops before its first step and says why (status 3).
    from tests.control.test_mpc import DRY, _observation

    controller, step_function = _direct_mpc()
    problem = controller._problem
    x0, parameters = controller.problem_inputs(_observation(), DRY)
    guess = controller._initial_guess(x0)
    bounds = (problem.lbx, problem.ubx, problem.lbg, problem.ubg)
    multipliers = np.zeros(len(problem.lbg))
    *_, status, iterations = step_function.qp(guess, parameters, *bounds, multipliers)
    assert (status, iterations) != (3, 0)  # the same QP, finite, is solved
    broken = parameters.copy()
    broken[-1] = np.nan  # the lane width
    step, lam_x, _, status, iterations = step_function.qp(guess, broken, *bounds, multipliers)
    assert (status, iterations) == (3, 0)
    assert all(np.isfinite(values).all() for values in (step, lam_x))


def test_the_blocks_of_a_qp_solved_again_give_the_same_answer() -> None:
    # What benchmarks/bench_qp.py times: the last QP's blocks, solved again without being
    # evaluated, take the same iterations; blocks of another size are refused.
    from tests.control.test_mpc import SNOW, _observation

    controller, direct = _direct_mpc()
    controller.reset()
    controller.act(_observation(speed_mps=18.0, lateral_offset_m=0.2), SNOW)
    iterations = controller._problem.solver.stats()["qp_iterations"]
    blocks, answer = direct.blocks, direct._out.copy()
    status, again = direct.solve_blocks(blocks)
    assert (status, again) == (0, iterations)
    np.testing.assert_array_equal(direct._out, answer)
    with pytest.raises(ValueError, match="block entries"):
        direct.solve_blocks(blocks[:-1])


def test_an_infeasible_qp_ends_at_the_cap_with_a_finite_answer() -> None:
    # Rows whose lower bound lies above their upper one (no step meets them): the solver runs
    # to its iteration cap and hands back finite numbers, so the controller's checks decide.
    from tests.control.test_mpc import SNOW, _observation

    controller, direct = _direct_mpc()
    problem = controller._problem
    observation = _observation(speed_mps=25.0, preview_curvature_1pm=np.full(31, 0.03))
    x0, parameters = controller.problem_inputs(observation, SNOW)
    lbg, ubg = problem.lbg.copy(), problem.ubg.copy()
    rate_rows = [i for i, name in enumerate(problem.constraint_names) if "steer_rate" in name]
    lbg[rate_rows], ubg[rate_rows] = 1.0, -1.0
    guess, multipliers = controller._initial_guess(x0), np.zeros(len(lbg))
    answer = direct.qp(guess, parameters, problem.lbx, problem.ubx, lbg, ubg, multipliers)
    step, lam_x, lam_g, status, iterations = answer
    assert (status, iterations) == (1, controller.config.qp_max_iterations)
    assert all(np.isfinite(values).all() for values in (step, lam_x, lam_g))
