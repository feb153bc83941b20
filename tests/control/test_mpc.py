"""VLM-CASE-MPC and its variants: unit behaviour, bad input, and the solvers' agreement."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.control.base import Observation
from vlm_case.control.mpc.config import MpcConfig, SolverKind
from vlm_case.control.mpc.controller import MpcController
from vlm_case.control.mpc.layout import NX
from vlm_case.control.mpc.rti import RealTimeIteration
from vlm_case.control.mpc.variants import VARIANTS, make_mpc
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.scenarios.paper import get_condition

PREVIEW = np.arange(0.0, 151.0, 5.0)
CLEAR_DAY = ContextInForce(get_condition("N1").context, 0.0, ContextStatus.CURRENT)


def _observation(**changes: object) -> Observation:
    values: dict[str, object] = {
        "time_s": 0.0,
        "s_m": 100.0,
        "lateral_offset_m": 0.0,
        "heading_error_rad": 0.0,
        "speed_mps": 20.0,
        "accel_mps2": 0.0,
        "steer_rad": 0.0,
        "x_m": 0.0,
        "y_m": 0.0,
        "yaw_rad": 0.0,
        "lane_width_m": 3.5,
        "preview_s_m": 100.0 + PREVIEW,
        "preview_curvature_1pm": np.zeros_like(PREVIEW),
        "target_speed_mps": 25.0,
        "lead_valid": False,
        "gap_m": math.inf,
        "lead_speed_mps": 0.0,
        "context": CLEAR_DAY,
    }
    values.update(changes)
    return Observation(**values)  # type: ignore[arg-type]


DRY = EnvelopeParameters(0.8, 1.0)
SNOW = EnvelopeParameters(0.2, 5 / 6)


@pytest.fixture(scope="module")
def case_mpc():  # type: ignore[no-untyped-def]
    return make_mpc("case-mpc")


def test_free_road_accelerates_toward_the_target(case_mpc) -> None:  # type: ignore[no-untyped-def]
    case_mpc.reset()
    output = case_mpc.act(_observation(), DRY)
    assert output.accel_mps2 > 0.5
    assert not output.diagnostics.fallback
    assert output.diagnostics.iterations > 0
    assert output.diagnostics.status


def test_snowy_curve_ahead_makes_it_brake_before_the_curve(case_mpc) -> None:  # type: ignore[no-untyped-def]
    curve = np.where(PREVIEW > 40.0, 1 / 195.5, 0.0)
    observation = _observation(speed_mps=25.0, preview_curvature_1pm=curve)
    case_mpc.reset()
    snowy = case_mpc.act(observation, SNOW)
    case_mpc.reset()
    dry = case_mpc.act(observation, DRY)
    assert snowy.accel_mps2 < -0.5
    assert dry.accel_mps2 > snowy.accel_mps2


def test_variants_plan_with_their_own_theta() -> None:
    fixed = make_mpc("fixed-envelope-mpc")
    assert fixed.theta_in_use(SNOW) == EnvelopeParameters(0.8, 1.0)
    friction_only = make_mpc("friction-only-mpc")
    assert friction_only.theta_in_use(SNOW) == EnvelopeParameters(0.2, 1.0)
    visibility_only = make_mpc("visibility-only-mpc")
    assert visibility_only.theta_in_use(SNOW).friction_coeff == 0.8
    assert visibility_only.theta_in_use(SNOW).observability == pytest.approx(5 / 6)
    base = make_mpc("base-mpc")
    assert not base.flags.use_envelope
    assert not any(
        name.startswith(("rss", "fric", "lat")) for name in base._problem.constraint_names
    )
    assert set(VARIANTS) == {
        "case-mpc",
        "base-mpc",
        "fixed-envelope-mpc",
        "friction-only-mpc",
        "visibility-only-mpc",
    }


def test_nan_observation_gives_the_fallback_never_nan(case_mpc) -> None:  # type: ignore[no-untyped-def]
    case_mpc.reset()
    output = case_mpc.act(_observation(lateral_offset_m=math.nan), DRY)
    assert output.diagnostics.fallback
    assert "not finite" in output.diagnostics.reason
    assert math.isfinite(output.accel_mps2)
    assert math.isfinite(output.steer_rad)


class _Broken:
    """A solver that raises, as CasADi does on an internal error."""

    def __call__(self, **_: object) -> object:
        raise RuntimeError("boom")

    def stats(self) -> dict[str, object]:
        return {}


def _with_broken_solver(
    controller: MpcController, monkeypatch: pytest.MonkeyPatch
) -> MpcController:
    broken = dataclasses.replace(controller._problem, solver=_Broken())  # type: ignore[arg-type]
    monkeypatch.setattr(controller, "_problem", broken)
    return controller


def test_solver_crash_gives_the_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    controller = _with_broken_solver(make_mpc("case-mpc", MpcConfig(rti_backup=False)), monkeypatch)
    output = controller.act(_observation(lead_valid=True, gap_m=40.0, lead_speed_mps=20.0), DRY)
    assert output.diagnostics.fallback
    assert "solver error: boom" in output.diagnostics.reason
    assert output.accel_mps2 < 0.0  # the fallback brakes


def test_a_converging_solver_crash_is_answered_by_the_rti_backup_first(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fatrop = make_mpc("case-mpc", MpcConfig(solver=SolverKind.FATROP))
    controller = _with_broken_solver(fatrop, monkeypatch)
    output = controller.act(_observation(lead_valid=True, gap_m=40.0, lead_speed_mps=20.0), DRY)
    assert not output.diagnostics.fallback
    assert output.diagnostics.status.startswith("rti backup")


def test_already_inside_the_safe_gap_brakes_and_reports(case_mpc) -> None:  # type: ignore[no-untyped-def]
    case_mpc.reset()
    output = case_mpc.act(_observation(lead_valid=True, gap_m=8.0, lead_speed_mps=15.0), SNOW)
    assert math.isfinite(output.accel_mps2)
    assert output.accel_mps2 < -1.0
    assert output.diagnostics.fallback or output.diagnostics.slack_used > 0.0


def test_already_outside_the_lane_returns_a_finite_action(case_mpc) -> None:  # type: ignore[no-untyped-def]
    case_mpc.reset()
    output = case_mpc.act(_observation(lateral_offset_m=1.2, heading_error_rad=0.05), DRY)
    assert math.isfinite(output.accel_mps2)
    assert output.steer_rad < 0.0  # steers back to the right, toward the lane
    assert output.diagnostics.fallback or output.diagnostics.slack_used > 0.0


@pytest.mark.parametrize(
    ("observation", "theta"),
    [
        (_observation(), DRY),
        (
            _observation(lead_valid=True, gap_m=45.0, lead_speed_mps=18.0),
            EnvelopeParameters(0.8, 0.5),
        ),
        (_observation(speed_mps=15.0, lateral_offset_m=0.2, heading_error_rad=-0.02), SNOW),
    ],
    ids=["free", "following", "snow-offset"],
)
def test_solver_modes_agree_on_the_converged_problem(
    observation: Observation, theta: EnvelopeParameters
) -> None:
    actions = []
    for solver in (SolverKind.FATROP, SolverKind.IPOPT):
        controller = make_mpc("case-mpc", MpcConfig(solver=solver, max_iterations=300))
        output = controller.act(observation, theta)
        assert not output.diagnostics.fallback, output.diagnostics.reason
        actions.append((output.accel_mps2, output.steer_rad))
    assert actions[0][0] == pytest.approx(actions[1][0], abs=1e-3)
    assert actions[0][1] == pytest.approx(actions[1][1], abs=1e-4)


@pytest.mark.parametrize(
    ("observation", "theta", "circle_cap", "accel_tol", "steer_tol"),
    [
        # To the QP's own accuracy: each step's QP stops at its solver's tolerance (1e-3 on
        # its residuals; rti.DIRECT_QP_OPTIONS), which leaves the fixed point off by
        # 2.8e-5 m/s^2 on the free road and 2.1e-5 behind a lead (within 1e-6 at 1e-5).
        (_observation(), DRY, 0.0, 1e-4, 1e-6),
        (
            _observation(lead_valid=True, gap_m=45.0, lead_speed_mps=18.0),
            EnvelopeParameters(0.8, 0.5),
            0.0,
            1e-4,
            1e-6,
        ),
        # On snow the friction circle is active. The default (cost-only Gauss-Newton) RTI
        # iteration cycles there (~0.1 m/s^2 in the first action); with the circle's curvature
        # in the Hessian (the rti_circle_weight_cap option) it converges.
        (
            _observation(speed_mps=15.0, lateral_offset_m=0.2, heading_error_rad=-0.02),
            SNOW,
            10.0,
            1e-3,
            1e-4,
        ),
    ],
    ids=["free", "following", "snow-offset-with-circle-curvature"],
)
def test_real_time_iterations_on_one_problem_converge_to_the_fatrop_solution(
    observation: Observation,
    theta: EnvelopeParameters,
    circle_cap: float,
    accel_tol: float,
    steer_tol: float,
) -> None:
    # The RTI mode takes one SQP step per control step; repeated on one fixed problem (no
    # shift, same initial state) its iterates must reach the converged solution.
    fatrop = MpcConfig(solver=SolverKind.FATROP, max_iterations=300, tolerance=1e-8)
    reference = make_mpc("case-mpc", fatrop)
    expected = reference.act(observation, theta)
    assert not expected.diagnostics.fallback
    config = MpcConfig(solver=SolverKind.RTI, rti_circle_weight_cap=circle_cap)
    rti = make_mpc("case-mpc", config)
    x0, parameters = rti.problem_inputs(observation, rti.theta_in_use(theta))
    problem = rti._problem
    solver: Any = problem.solver
    guess = rti._initial_guess(x0)
    warm: dict[str, object] = {}
    for _ in range(60):
        result = solver(
            x0=guess,
            p=parameters,
            lbx=problem.lbx,
            ubx=problem.ubx,
            lbg=problem.lbg,
            ubg=problem.ubg,
            **warm,
        )
        guess = np.asarray(result["x"]).ravel()
        warm = {"lam_x0": result["lam_x"], "lam_g0": result["lam_g"]}
    assert guess[NX] == pytest.approx(expected.accel_mps2, abs=accel_tol)
    assert guess[NX + 1] == pytest.approx(expected.steer_rad, abs=steer_tol)


def test_vlm_mpc_reads_the_context_and_keeps_a_long_headway() -> None:
    from vlm_case.control.vlm_mpc.controller import VlmMpcController
    from vlm_case.sim.route import load_route

    controller = VlmMpcController(load_route("town04"))
    fog = ContextInForce(get_condition("L2").context, 0.5, ContextStatus.CURRENT)
    observation = _observation(lead_valid=True, gap_m=40.0, lead_speed_mps=20.0, context=fog)
    output = controller.act(observation, DRY)
    assert output.accel_mps2 < 0.0  # 40 m at 20 m/s is well inside its 2.8 s headway
    assert output.accel_mps2 >= controller.config.accel_min_mps2
    assert not output.diagnostics.fallback
    free = controller.act(_observation(speed_mps=10.0), DRY)
    assert free.accel_mps2 > 0.0


@pytest.mark.parametrize(
    ("status", "falls_back"),
    [("maximum iterations reached", False), ("primal infeasible", True)],
)
def test_vlm_mpc_applies_a_capped_qp_iterate_and_brakes_on_a_failed_one(
    status: str, falls_back: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    from vlm_case.control.vlm_mpc.controller import VlmMpcController
    from vlm_case.sim.route import load_route

    controller = VlmMpcController(load_route("town04"))
    solve: Any = controller._solver

    class Capped:
        def __call__(self, **arguments: object) -> object:
            return solve(**arguments)

        def stats(self) -> dict[str, object]:
            return {"success": False, "return_status": status}

    monkeypatch.setattr(controller, "_solver", Capped())
    output = controller.act(_observation(speed_mps=10.0), DRY)
    assert output.diagnostics.fallback is falls_back
    assert output.diagnostics.status == status
    if falls_back:
        assert output.accel_mps2 == controller.config.accel_min_mps2
        assert status in output.diagnostics.reason
    else:
        assert output.accel_mps2 > 0.0  # its own (free-road) action


def test_an_over_budget_solve_gives_the_fallback_when_enforced() -> None:
    strict = make_mpc("case-mpc", MpcConfig(time_budget_s=1e-9, enforce_time_budget=True))
    output = strict.act(_observation(), DRY)
    assert output.diagnostics.fallback
    assert "budget" in output.diagnostics.reason
    relaxed = make_mpc("case-mpc", MpcConfig(time_budget_s=1e-9))
    reported = relaxed.act(_observation(), DRY)
    assert not reported.diagnostics.fallback
    assert reported.diagnostics.reason == "over the time budget"


@pytest.mark.parametrize(
    ("observation", "theta"),
    [
        (_observation(speed_mps=15.0, lateral_offset_m=0.3, heading_error_rad=-0.02), SNOW),
        (_observation(lead_valid=True, gap_m=30.0, lead_speed_mps=10.0), DRY),
        (_observation(preview_curvature_1pm=np.full_like(PREVIEW, 0.01), speed_mps=15.0), SNOW),
    ],
    ids=["offset on snow", "lead ahead", "snowy curve"],
)
def test_the_direct_step_is_the_conic_step_and_meets_its_linear_rows(
    observation: Observation, theta: EnvelopeParameters, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The rti mode calls a compiled QP solver directly (ocp_ipm, or HPIPM); interpreted, it
    # goes through CasADi's conic interface to HPIPM. All solve one QP, so at one tolerance
    # the steps and multipliers agree to it, and each step meets the linear rows the
    # controller checks it by (the initial state and the steering rate).
    from vlm_case.codegen import CompileMode
    from vlm_case.control.mpc import rti
    from vlm_case.control.mpc.problem import build_problem

    # Made before any patch: the controllers share one problem per configuration, built with
    # the options in force when first asked for, so each step builds a problem of its own.
    controllers = {
        mode: make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI, compile_mode=mode))
        for mode in (CompileMode.COMPILED, CompileMode.INTERPRETED)
    }

    def step(mode: CompileMode) -> dict[str, np.ndarray]:
        controller = controllers[mode]
        problem = build_problem(controller.config, controller.envelope, True)
        assert controller.compiled is (mode is CompileMode.COMPILED)
        assert isinstance(problem.solver, RealTimeIteration)
        assert problem.solver.direct is (mode is CompileMode.COMPILED)
        x0, parameters = controller.problem_inputs(observation, theta)
        result = problem.solver(
            x0=controller._initial_guess(x0),
            p=parameters,
            lbx=problem.lbx,
            ubx=problem.ubx,
            lbg=problem.lbg,
            ubg=problem.ubg,
        )
        rows = problem.rti_checked_rows
        excess = np.maximum(problem.lbg - result["g"], result["g"] - problem.ubg)
        assert float(excess[rows].max()) < 1e-6
        assert all(np.isfinite(value).all() for value in result.values())
        return result

    def assert_same_step(found: dict[str, np.ndarray], conic: dict[str, np.ndarray]) -> None:
        np.testing.assert_allclose(found["x"], conic["x"], atol=1e-3)
        np.testing.assert_allclose(found["g"], conic["g"], atol=1e-3)
        for name in ("lam_x", "lam_g"):
            scale = 1.0 + np.abs(conic[name])
            assert float(np.max(np.abs(found[name] - conic[name]) / scale)) < 1e-2, name

    assert rti.DIRECT_QP_SOLVER == "ocp_ipm"
    shipped = step(CompileMode.COMPILED)
    conic = step(CompileMode.INTERPRETED)
    tight = {name: (rti.QP_TOLERANCE, mu0) for name, (_, mu0) in rti.DIRECT_QP_OPTIONS.items()}
    monkeypatch.setattr(rti, "DIRECT_QP_OPTIONS", tight)
    assert_same_step(step(CompileMode.COMPILED), conic)
    monkeypatch.setattr(rti, "DIRECT_QP_SOLVER", "hpipm")
    assert_same_step(step(CompileMode.COMPILED), conic)
    # The shipped tolerance (1e-3) moves the first action little.
    assert shipped["x"][NX] == pytest.approx(conic["x"][NX], abs=1e-3)
    assert shipped["x"][NX + 1] == pytest.approx(conic["x"][NX + 1], abs=1e-4)
    np.testing.assert_allclose(shipped["x"], conic["x"], atol=1e-2)


def test_the_direct_step_meets_the_initial_state_even_when_its_qp_stops_early() -> None:
    # Cold-started too fast into a snowy curve, this QP needs more interior-point iterations
    # than the cap allows through conic; the direct call folds the initial state's step into
    # stage 0, so the step keeps the measured state exactly whatever its QP solver does.
    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI, qp_max_iterations=3))
    problem = controller._problem
    observation = _observation(preview_curvature_1pm=np.full_like(PREVIEW, 0.02), speed_mps=22.0)
    x0, parameters = controller.problem_inputs(observation, SNOW)
    guess = controller._initial_guess(x0)
    result = problem.solver(
        x0=guess, p=parameters, lbx=problem.lbx, ubx=problem.ubx, lbg=problem.lbg, ubg=problem.ubg
    )
    assert problem.solver.stats()["qp_iterations"] == 3  # stopped by the cap
    np.testing.assert_array_equal(result["x"][:NX], x0)
    initial = [i for i, name in enumerate(problem.constraint_names) if name.startswith("init")]
    assert np.abs(result["g"][initial]).max() == 0.0


def test_the_direct_call_refuses_inputs_of_the_wrong_length() -> None:
    # The compiled call reads each input through a fixed buffer of its own length: a short
    # or long vector is refused before C sees it (it used to read past the array's end).
    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI))
    problem = controller._problem
    assert isinstance(problem.solver, RealTimeIteration)
    if not problem.solver.direct:
        pytest.skip("no C compiler: the rti mode goes through conic")
    x0, parameters = controller.problem_inputs(_observation(), SNOW)
    guess = controller._initial_guess(x0)
    bounds = {"lbx": problem.lbx, "ubx": problem.ubx, "lbg": problem.lbg, "ubg": problem.ubg}
    good = problem.solver(x0=guess, p=parameters, **bounds)
    longer = np.append(parameters, 0.0)
    for wrong in ({"x0": guess[:-1], "p": parameters}, {"x0": guess, "p": longer}):
        with pytest.raises(ValueError, match="broadcast"):
            problem.solver(**wrong, **bounds)
    with pytest.raises(ValueError, match="broadcast"):
        problem.solver(x0=guess, p=parameters, **{**bounds, "lbg": problem.lbg[:-1]})
    again = problem.solver(x0=guess, p=parameters, **bounds)  # nothing was left behind
    np.testing.assert_array_equal(again["x"], good["x"])


def test_a_real_time_iteration_above_the_curve_speed_profile_brakes_as_it_asks() -> None:
    # 18 m/s on snow, 100 m before a curve of radius 50 m (sqrt(f_m mu g / kappa) = 9.1 m/s),
    # just under the profile here (18.35 m/s) but not after the actuator's lag:
    # whatever the single SQP step plans, the command applied is at most the profile's
    # ceiling, which here brakes; from rest on a straight the profile holds nothing back.
    from vlm_case.envelope.anticipation import (
        anticipation_accel_ceiling_mps2,
        curve_speed_profile_mps,
    )

    curve = np.where(PREVIEW >= 100.0, 0.02, 0.0)
    observation = _observation(speed_mps=18.0, preview_curvature_1pm=curve)
    controller = make_mpc("case-mpc", MpcConfig(solver=SolverKind.RTI))
    profile = curve_speed_profile_mps(
        observation.preview_s_m, curve, SNOW.friction_coeff, controller.envelope
    )
    ceiling = anticipation_accel_ceiling_mps2(
        18.0, observation.s_m, observation.preview_s_m, profile, accel_lag_s=0.2
    )
    assert controller.config.accel_min_mps2 < ceiling < 0.0
    for _ in range(5):  # the first step and four warm-started ones
        output = controller.act(observation, SNOW)
        assert output.accel_mps2 <= ceiling + 1e-12
    controller.reset()
    start = controller.act(_observation(speed_mps=0.0, target_speed_mps=25.0), DRY)
    assert start.accel_mps2 == pytest.approx(controller.config.accel_max_mps2)


def test_without_a_compiled_qp_solver_the_rti_mode_goes_through_conic(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import vlm_case.control.mpc.rti as rti
    from vlm_case.codegen import CompileError, CompileMode
    from vlm_case.control.mpc.problem import build_problem
    from vlm_case.envelope.config import EnvelopeConfig

    def no_compiler(*_: object) -> None:
        raise CompileError("no C compiler found")

    monkeypatch.setattr(rti, "_direct", no_compiler)
    automatic = MpcConfig(solver=SolverKind.RTI, compile_mode=CompileMode.AUTO)
    with pytest.warns(UserWarning, match="conic interface"):
        problem = build_problem(automatic, EnvelopeConfig(), True)
    assert isinstance(problem.solver, RealTimeIteration)
    assert not problem.solver.direct
    strict = dataclasses.replace(automatic, compile_mode=CompileMode.COMPILED)
    with pytest.raises(CompileError, match="no C compiler"):
        build_problem(strict, EnvelopeConfig(), True)
