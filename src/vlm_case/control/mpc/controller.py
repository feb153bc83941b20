"""The MPC as a :class:`~vlm_case.control.base.Controller`: VLM-CASE-MPC and its baselines.

Each control step:

1. theta in use: the context's mu and o_f, or the nominal values for what is not adapted.
2. The initial state from the observation, the curvature at the arc lengths the previous
   plan predicts (the current speed on the first step), the largest curvature ahead of
   every stage (for the shared-budget braking) and the curve-speed limit of every predicted
   state (:mod:`vlm_case.envelope.anticipation`).
3. Speed reference: the lead's speed while following within the follow range, the target
   speed otherwise (never above the target).
4. Outside the validated domain (:mod:`.domain`) no solver is called: the fallback acts.
   Otherwise solve, warm-started from the previous solution shifted by one step; a failed
   fatrop or IPOPT solve gets one real-time iteration of the same problem first.
5. Apply the first action if the solver converged or stopped at a primal-feasible point;
   otherwise apply the fallback: brake at the envelope's b(mu) while holding the lane, passed
   through the safety filter so that it lies in U_safe.
6. A real-time iteration's first action is exact only where its linearisation is: it is
   projected onto the friction circle at the current state, and in the rti mode (with the
   envelope's curve-speed profile) held to the braking the profile asks for where the car is
   at or above it.
   Without that, on the approach to a snowy curve, the iteration's commands alternated
   between +1.65 and -1.6 m/s^2 from plans with large slacks and the car kept its speed
   (docs/design.md, "Solvers").
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from vlm_case.control.base import ControlDiagnostics, ControlOutput, Observation, lane_state
from vlm_case.control.mpc.attempt import AttemptKind, SolveAttempt, error_attempt
from vlm_case.control.mpc.config import MpcConfig, SolverKind, VariantFlags
from vlm_case.control.mpc.domain import DOMAIN, implausible_problem_data
from vlm_case.control.mpc.layout import NX
from vlm_case.control.mpc.problem import MpcProblem, shared_problem
from vlm_case.control.preview import curvature_over_window, stopping_window_m
from vlm_case.envelope.anticipation import (
    STRAIGHT_SPEED_MPS,
    anticipation_accel_ceiling_mps2,
    curve_speed_profile_mps,
    speed_limit_at_mps,
)
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import DEFAULT_LANE_WIDTH_M, Action, evaluate_envelope
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.envelope.safety_filter import filter_action

FEASIBILITY_TOL = 1e-2
"""A non-converged iterate whose hard constraints (dynamics, friction circle, rate limits) are
violated by less than this is still applied: its plan is physically consistent, only not
optimal. The softened RSS and lateral rows do not count (their slack is free)."""

NO_LEAD_GAP_M = 1000.0
"""Gap used in the prediction without a lead (its rows are switched off by a flag)."""

MAX_OBSERVABILITY = 1.0 - 1e-9
"""o_f is kept just below 1 so the margin's (1 - o_f)^alpha stays differentiable."""


class MpcController:
    """A receding-horizon controller over the envelope (see module docstring).

    Args:
        name: the controller's name in logs (e.g. ``"case-mpc"``).
        config: the settings every variant shares.
        flags: what makes the variant (envelope on or off, which parameters it adapts).
        envelope: envelope parameters shared with the monitor.
    """

    def __init__(
        self,
        name: str,
        config: MpcConfig,
        flags: VariantFlags,
        envelope: EnvelopeConfig | None = None,
    ) -> None:
        self.name = name
        self.config = config
        self.flags = flags
        self.envelope = envelope if envelope is not None else EnvelopeConfig()
        self._rows = config.envelope_for_mpc(self.envelope)  # the envelope as the rows use it
        use = flags.use_envelope
        self._problem: MpcProblem = shared_problem(config, self.envelope, use)
        # A converging solver that fails falls back first on one real-time iteration of the
        # same problem from the same warm start, and only then on the braking fallback.
        self._backup: MpcProblem | None = None
        if config.solver is not SolverKind.RTI and config.rti_backup:
            rti = replace(config, solver=SolverKind.RTI)
            self._backup = shared_problem(rti, self.envelope, use, backup=True)
        self._previous: np.ndarray | None = None
        self._multipliers: tuple[np.ndarray, np.ndarray] | None = None
        self._last_command = (0.0, 0.0)
        self._profile_mps = np.empty(0)  # the curve-speed profile of the current step

    @property
    def compiled(self) -> bool:
        """Whether the NLP's functions run compiled (else in CasADi's interpreter)."""
        return self._problem.compiled

    def reset(self) -> None:
        """Forget the warm start and the last command."""
        self._previous = None
        self._multipliers = None
        self._last_command = (0.0, 0.0)

    def theta_in_use(self, theta: EnvelopeParameters) -> EnvelopeParameters:
        """The parameters this variant plans with (the nominal ones where it does not adapt)."""
        config, flags = self.config, self.flags
        friction = theta.friction_coeff if flags.adapt_friction else config.nominal_friction
        observability = (
            theta.observability if flags.adapt_visibility else config.nominal_observability
        )
        return EnvelopeParameters(friction, observability)

    def _stage_road(
        self, observation: Observation, friction: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The road as each stage meets it: curvature, braking curvature, speed limit.

        Stages sit at the arc lengths the previous plan predicts (the current speed on the
        first step). Returns the curvature at stages 0 .. N-1, the largest |curvature| within
        each one's stopping distance (the shared-budget braking of its RSS row), and the
        anticipation speed limit at the states x_1 .. x_N (no limit without the envelope or
        with ``anticipation`` off).
        """
        n, dt = self.config.horizon_steps, self.config.step_s
        if self._previous is not None:
            speeds = self._previous[self._problem.speed_indices]
        else:
            speeds = np.full(n, observation.speed_mps)
        speeds = np.maximum(speeds, 0.0)
        positions = observation.s_m + np.concatenate([[0.0], np.cumsum(speeds * dt)])
        stage_s, next_s = positions[:-1], positions[1:]
        preview_s, preview_k = observation.preview_s_m, observation.preview_curvature_1pm
        curvature = np.interp(stage_s, preview_s, preview_k)
        window = stopping_window_m(speeds, friction, self.envelope)
        braking_curvature = curvature_over_window(preview_s, preview_k, stage_s, window)
        if self.flags.use_envelope and self.config.anticipation:
            profile = curve_speed_profile_mps(preview_s, preview_k, friction, self.envelope)
            limits = speed_limit_at_mps(next_s, preview_s, profile)
            self._profile_mps = profile
        else:
            limits = np.full(n, STRAIGHT_SPEED_MPS)
        return curvature, braking_curvature, limits

    def _initial_guess(self, x0: np.ndarray) -> np.ndarray:
        problem = self._problem
        if self._previous is None:
            guess = np.zeros(problem.n_variables)
            for k in range(self.config.horizon_steps + 1):
                start = problem.stage_slice(k).start
                guess[start : start + NX] = x0
            return guess
        # Shift by one stage; repeat the last stage; the first state is the measurement.
        shifted = problem.shift_stages(self._previous)
        shifted[:NX] = x0
        return shifted

    def problem_inputs(
        self, observation: Observation, used: EnvelopeParameters
    ) -> tuple[np.ndarray, np.ndarray]:
        """The initial state and the parameter vector of this step's NLP.

        The parameter vector is empty when the initial state is not finite (the caller falls
        back then).

        Args:
            observation: what the car measures now.
            used: the parameters this variant plans with (:meth:`theta_in_use`).
        """
        config = self.config
        follow = observation.lead_valid and observation.gap_m < config.follow_range_m
        speed_ref = observation.target_speed_mps
        if follow:
            speed_ref = min(speed_ref, observation.lead_speed_mps)
        gap = observation.gap_m if observation.lead_valid else NO_LEAD_GAP_M
        relative = (
            observation.lead_speed_mps - observation.speed_mps if observation.lead_valid else 0.0
        )
        x0 = np.array(
            [
                observation.lateral_offset_m,
                observation.heading_error_rad,
                observation.speed_mps,
                gap,
                relative,
                observation.accel_mps2,
                self._last_command[0],
                self._last_command[1],
            ]
        )
        if not np.isfinite(x0).all():
            return x0, np.empty(0)
        curvature, curvature_max, limits = self._stage_road(observation, used.friction_coeff)
        parameters = self._problem.layout.pack(
            x0,
            curvature,
            curvature_max,
            limits,
            used.friction_coeff,
            min(used.observability, MAX_OBSERVABILITY),
            speed_ref,
            float(observation.lead_valid),
            float(follow),
            observation.lane_width_m,
        )
        return x0, parameters

    def _shifted_multipliers(self) -> tuple[np.ndarray, np.ndarray]:
        """The previous solution's multipliers moved one stage on, like its primal values."""
        assert self._multipliers is not None
        bounds, rows = self._multipliers
        return self._problem.shift_stages(bounds), rows[self._problem.shifted_rows]

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        """Solve the MPC for one control step (see module docstring)."""
        start = time.perf_counter()
        used = self.theta_in_use(theta)
        config, problem = self.config, self._problem
        x0, parameters = self.problem_inputs(observation, used)
        bad_data = implausible_problem_data(x0, parameters, problem.layout)
        if bad_data:
            self._previous, self._multipliers = None, None
            return self._fallback(observation, used, start, bad_data)
        guess = self._initial_guess(x0)
        attempt = self._solve(problem, guess, parameters, x0, used)
        if not attempt.usable and self._backup is not None:
            attempt = self._solve(self._backup, guess, parameters, x0, used)
        if attempt.keeps_iterate:
            self._previous, self._multipliers = attempt.solution, attempt.multipliers
        else:
            self._previous, self._multipliers = None, None
        if not attempt.usable:
            return self._fallback(
                observation, used, start, attempt.reason, attempt.iterations, attempt.status
            )
        solution, constraints = attempt.solution, attempt.constraints
        iterations, status = attempt.iterations, attempt.status
        late = time.perf_counter() - start > config.time_budget_s
        if late and config.enforce_time_budget:
            # Too late for this control period: the plan is kept as the next warm start, but
            # the action applied now is the fallback.
            reason = f"solve took longer than the {1e3 * config.time_budget_s:.0f} ms budget"
            return self._fallback(observation, used, start, reason, iterations, status)
        accel, steer = attempt.accel_mps2, attempt.steer_rad
        if attempt.rti and not attempt.backup:
            accel = self._under_the_profile(accel, observation)
        self._last_command = (accel, steer)
        slack = float(solution[problem.slack_indices].sum())
        elapsed = time.perf_counter() - start
        return ControlOutput(
            accel_mps2=accel,
            steer_rad=steer,
            diagnostics=ControlDiagnostics(
                solve_time_s=elapsed,
                iterations=iterations,
                status=status,
                slack_used=slack,
                fallback=False,
                reason="over the time budget" if late else "",
                active_constraints=self._active_first_stage(constraints),
                theta_used=used,
            ),
        )

    def _solve(
        self,
        problem: MpcProblem,
        guess: np.ndarray,
        parameters: np.ndarray,
        x0: np.ndarray,
        theta: EnvelopeParameters,
    ) -> SolveAttempt:
        """One solver call of ``problem`` (the primary or its RTI backup); changes no state."""
        backup = problem is self._backup
        rti = backup or self.config.solver is SolverKind.RTI
        arguments = {
            "x0": guess,
            "p": parameters,
            "lbx": problem.lbx,
            "ubx": problem.ubx,
            "lbg": problem.lbg,
            "ubg": problem.ubg,
        }
        if self._multipliers is not None and not backup:
            arguments["lam_x0"], arguments["lam_g0"] = self._shifted_multipliers()
        try:
            result = problem.solver(**arguments)
            stats = problem.solver.stats()
        except RuntimeError as error:
            return error_attempt(f"solver error: {error}", rti, backup)
        solution = np.asarray(result["x"]).ravel()
        constraints = np.asarray(result["g"]).ravel()
        lam_g = np.asarray(result["lam_g"]).ravel()
        if backup:
            lam_g[problem.dynamics_rows] *= -1.0  # its gap rows carry the opposite sign
        multipliers = (np.asarray(result["lam_x"]).ravel(), lam_g)
        excess = np.maximum(problem.lbg - constraints, constraints - problem.ubg)
        # A converging solver must deliver a consistent plan. A real-time iteration is inexact
        # by design: its first action is checked on the initial state and steering rate, and
        # its (linearised) friction circle is enforced exactly by projection.
        checked = problem.rti_checked_rows if rti else problem.hard_rows
        violation = float(np.max(excess[checked], initial=0.0))
        status = str(stats.get("return_status", "unknown"))
        if backup:
            status = f"rti backup ({status})"
        finite = bool(np.isfinite(solution).all())
        usable = finite and (bool(stats.get("success", False)) or violation < FEASIBILITY_TOL)
        accel, steer = float(solution[NX]), float(solution[NX + 1])
        if usable and rti:
            accel, steer = self._onto_friction_circle(accel, steer, x0, theta)
        return SolveAttempt(
            kind=AttemptKind.USABLE if usable else AttemptKind.UNUSABLE,
            rti=rti,
            backup=backup,
            solution=solution,
            constraints=constraints,
            multipliers=multipliers,
            iterations=int(stats.get("iter_count", 0)),
            status=status,
            reason=f"solver status {status}, violation {violation:.2e}",
            accel_mps2=accel,
            steer_rad=steer,
        )

    def _under_the_profile(self, accel: float, observation: Observation) -> float:
        """A real-time iteration's command, held to the braking the curve-speed profile asks
        for now (its ceiling, as the safety filter computes it, where that is negative). The
        profile is this step's, from :meth:`_stage_road`.

        Where the ceiling is positive the car is below the profile and the plan's own
        profile rows govern: the ceiling assumes one constant acceleration to the end of the
        preview and would slow every start (2.2 instead of 3 m/s^2 from rest on Town04).
        Without the envelope's profile nothing is held. fatrop's RTI backup is not held
        either, so that the converged modes record what they did at results version 3 (the
        usability rule of every mode is the recoverability issue's).
        """
        if not (self.flags.use_envelope and self.config.anticipation):
            return accel
        ceiling = anticipation_accel_ceiling_mps2(
            observation.speed_mps,
            observation.s_m,
            observation.preview_s_m,
            self._profile_mps,
            accel_mps2=observation.accel_mps2,
            accel_lag_s=self.config.accel_lag_s,
        )
        if ceiling >= 0.0 or accel <= ceiling:
            return accel
        return max(ceiling, self.config.accel_min_mps2)

    def _onto_friction_circle(
        self, accel: float, steer: float, x0: np.ndarray, theta: EnvelopeParameters
    ) -> tuple[float, float]:
        """Scale the first action radially onto the friction circle if it lies outside.

        The circle acts on the acceleration the command produces after one step of the lag
        (``a_next``) and the lateral acceleration of the steer at the current speed, as the
        NLP's ``fric0`` row does; the real-time iteration only satisfies its linearisation.
        """
        config, envelope = self.config, self._rows
        speed, a_act = float(x0[2]), float(x0[5])
        gain = config.step_s / config.accel_lag_s
        accel_next = a_act + gain * (accel - a_act)
        lateral = speed**2 * math.tan(steer) / envelope.wheelbase_m
        limit = envelope.friction_margin * theta.friction_coeff * envelope.gravity_mps2
        demand = math.hypot(accel_next, lateral)
        if demand <= limit:
            return accel, steer
        scale = limit / demand
        accel = a_act + (scale * accel_next - a_act) / gain
        accel = min(max(accel, config.accel_min_mps2), config.accel_max_mps2)
        if speed > 0.0:
            steer = math.atan(scale * lateral * envelope.wheelbase_m / speed**2)
        return accel, steer

    def _active_first_stage(self, constraints: np.ndarray) -> tuple[str, ...]:
        """Names of the first stage's rows that sit at a bound."""
        problem = self._problem
        rows = problem.first_stage_rows
        room = np.minimum(
            constraints[rows] - problem.lbg[rows], problem.ubg[rows] - constraints[rows]
        )
        return tuple(problem.constraint_names[i] for i in rows[room < 1e-6])

    def _fallback(
        self,
        observation: Observation,
        theta: EnvelopeParameters,
        start: float,
        reason: str,
        iterations: int = 0,
        status: str = "fallback",
    ) -> ControlOutput:
        """Brake at b(mu) while holding the lane, filtered into U_safe."""

        # The fallback must act even on a broken observation: read what is not finite as
        # centred, at rest, on a straight lane of the usual width and without a lead, and
        # what lies beyond the domain as its edge.
        def clean(value: float, limit: float = math.inf) -> float:
            return max(-limit, min(limit, value)) if math.isfinite(value) else 0.0

        domain = DOMAIN
        gap_known = observation.lead_valid and math.isfinite(observation.gap_m)
        width = observation.lane_width_m
        sane = replace(
            observation,
            lateral_offset_m=clean(observation.lateral_offset_m, domain.max_lateral_offset_m),
            heading_error_rad=clean(observation.heading_error_rad, domain.max_heading_error_rad),
            speed_mps=max(clean(observation.speed_mps, domain.max_speed_mps), 0.0),
            lane_width_m=width if 0.0 < width <= domain.max_lane_width_m else DEFAULT_LANE_WIDTH_M,
            lead_valid=gap_known,
            lead_speed_mps=max(clean(observation.lead_speed_mps, domain.max_speed_mps), 0.0),
        )
        e_y, e_psi = sane.lateral_offset_m, sane.heading_error_rad
        curvature = clean(float(observation.preview_curvature_1pm[0]), domain.max_curvature_1pm)
        state = lane_state(sane, abs(curvature))  # the braking available here, now
        braking = float(
            evaluate_envelope(state, Action(0.0, 0.0), theta, self.envelope).braking_mps2
        )
        hold = math.atan(self.envelope.wheelbase_m * curvature) - 0.1 * e_y - 0.5 * e_psi
        hold = max(-self.config.steer_max_rad, min(self.config.steer_max_rad, hold))
        safe = filter_action(state, Action(-braking, hold), theta, self.envelope)
        accel = max(self.config.accel_min_mps2, min(self.config.accel_max_mps2, safe.accel_mps2))
        steer = max(-self.config.steer_max_rad, min(self.config.steer_max_rad, safe.steer_rad))
        self._last_command = (accel, steer)
        return ControlOutput(
            accel_mps2=accel,
            steer_rad=steer,
            diagnostics=ControlDiagnostics(
                solve_time_s=time.perf_counter() - start,
                iterations=iterations,
                status=status,
                fallback=True,
                reason=reason,
                theta_used=theta,
            ),
        )
