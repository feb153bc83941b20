"""The MPC's nonlinear program, stage by stage: decision variables, rows and cost terms.

:class:`Stages` collects the program in the order fatrop's structure detection needs (each
stage's state, then its control; each stage's rows in turn) and :func:`add_stage` writes one
stage's rows and cost terms:

1. the dynamics ``x_{k+1} = F(x_k, u_k)`` (and the initial state at stage 0);
2. the steering-rate and jerk limits;
3. the cornering penalty and the path-demand term, as slack rows;
4. with the envelope: the friction circle (hard), the RSS and lateral rows (softened) and the
   curve-speed profile (softened);
5. the stage cost: squared residuals (kept apart, for the RTI's Gauss-Newton Hessian) plus
   the exact (L1) slack penalties.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from vlm_case.casadi_ops import CASADI
from vlm_case.control.mpc.config import MpcConfig, SolverKind
from vlm_case.control.mpc.layout import NU, NX, SCALARS, STATE, ParameterLayout
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import envelope_terms
from vlm_case.envelope.longitudinal import observability_margin_m

INF = float("inf")


@dataclass(frozen=True)
class ProblemData:
    """The NLP's parameter vector and what each part of it means.

    Attributes:
        p: the parameter vector (its layout: :class:`ParameterLayout`).
        x0: the initial state.
        curvature: the lane curvature at each stage.
        curvature_max: the largest curvature within each stage's stopping distance.
        speed_limit: the curve-speed profile at each next state.
        friction, observability: theta.
        speed_ref: the target speed.
        lead_flag: 1 with a lead in view, 0 without (the longitudinal rows off).
        follow_flag: 1 while within the follow range (the spacing tracked).
        lane_width: the lane width.
        limit: the friction budget ``f_m mu g``.
        path_limit: the path-demand term's budget (the tolerance above ``limit``).
    """

    p: Any
    x0: Any
    curvature: Any
    curvature_max: Any
    speed_limit: Any
    friction: Any
    observability: Any
    speed_ref: Any
    lead_flag: Any
    follow_flag: Any
    lane_width: Any
    limit: Any
    path_limit: Any

    @classmethod
    def symbols(
        cls, layout: ParameterLayout, config: MpcConfig, rows: EnvelopeConfig
    ) -> ProblemData:
        """The parameter vector as CasADi symbols, split into its parts."""
        n = layout.horizon
        p = ca.SX.sym("p", layout.size)
        friction, observability, speed_ref, lead_flag, follow_flag, lane_width = (
            p[layout.scalar(name)] for name in SCALARS
        )
        limit = rows.friction_margin * friction * rows.gravity_mps2
        return cls(
            p=p,
            x0=p[:NX],
            curvature=p[NX : NX + n],
            curvature_max=p[NX + n : NX + 2 * n],
            speed_limit=p[layout.speed_limits],
            friction=friction,
            observability=observability,
            speed_ref=speed_ref,
            lead_flag=lead_flag,
            follow_flag=follow_flag,
            lane_width=lane_width,
            limit=limit,
            path_limit=(1.0 + config.path_demand_tolerance) * limit,
        )


@dataclass
class Stages:
    """The program as it is written: variables with bounds, rows with bounds, cost terms.

    Attributes:
        xs, us: the states (N + 1) and controls (N).
        variables, lbx, ubx: the decision variables in fatrop's order, with their bounds.
        constraints, lbg, ubg, equality, names, stages: the rows, their bounds, whether each
            is an equality, its name (kind and stage, e.g. ``rss3``) and its stage.
        stage_rows: non-dynamics rows per stage (HPIPM's ``ng``).
        residuals: r_i with cost sum(r_i^2) (``sqrt(w_i) e_i``).
        linear_cost: the exact (L1) penalty terms.
        circle_rows, circle_terms: the friction circle's rows and its two terms per row, for
            the RTI Hessian's Gauss-Newton form of the circle's curvature.
    """

    xs: list[Any]
    us: list[Any]
    variables: list[Any] = field(default_factory=list)
    lbx: list[float] = field(default_factory=list)
    ubx: list[float] = field(default_factory=list)
    constraints: list[Any] = field(default_factory=list)
    lbg: list[float] = field(default_factory=list)
    ubg: list[float] = field(default_factory=list)
    equality: list[bool] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    stages: list[int] = field(default_factory=list)
    stage_rows: list[int] = field(default_factory=list)
    residuals: list[Any] = field(default_factory=list)
    linear_cost: list[Any] = field(default_factory=list)
    circle_rows: list[int] = field(default_factory=list)
    circle_terms: list[Any] = field(default_factory=list)
    current_stage: int = 0

    @classmethod
    def start(cls, config: MpcConfig) -> Stages:
        """The decision variables of a horizon, bounded by the actuator limits (slacks >= 0)."""
        n = config.horizon_steps
        program = cls(
            xs=[ca.SX.sym(f"x{k}", NX) for k in range(n + 1)],
            us=[ca.SX.sym(f"u{k}", NU) for k in range(n)],
            stage_rows=[0] * (n + 1),
        )
        u_low = [config.accel_min_mps2, -config.steer_max_rad, *[0.0] * (NU - 2)]
        u_high = [config.accel_max_mps2, config.steer_max_rad, *[INF] * (NU - 2)]
        for k in range(n + 1):
            program.variables.append(program.xs[k])
            program.lbx += [-INF] * NX
            program.ubx += [INF] * NX
            if k < n:
                program.variables.append(program.us[k])
                program.lbx += u_low
                program.ubx += u_high
        return program

    def add(self, expr: Any, low: float, high: float, name: str) -> None:
        """One row ``low <= expr <= high`` of the current stage."""
        self.constraints.append(expr)
        self.lbg.append(low)
        self.ubg.append(high)
        self.equality.append(low == high)
        self.names.append(name)
        self.stages.append(self.current_stage)
        if not name.startswith("dyn"):
            self.stage_rows[self.current_stage] += 1

    def square(self, weight: float, error: Any, flag: Any = 1.0) -> None:
        """The cost term ``weight error^2`` (times ``flag``^2), kept as a residual."""
        self.residuals.append(flag * math.sqrt(weight) * error)

    def tracking(
        self, x: Any, data: ProblemData, config: MpcConfig, rows: EnvelopeConfig, scale: float
    ) -> None:
        """Lane keeping, speed and (within the follow range) spacing for one state."""
        weights = config.weights
        e_y, e_psi, v, s = x[0], x[1], x[2], x[3]
        margin = observability_margin_m(v, data.observability, rows, CASADI)
        spacing_target = config.standstill_spacing_m + config.time_headway_s * v + margin
        self.square(scale * weights.lateral_offset, e_y)
        self.square(scale * weights.heading_error, e_psi)
        self.square(scale * weights.speed, v - data.speed_ref)
        self.square(scale * weights.spacing, s - spacing_target, data.follow_flag)


def _dynamics(x: Any, u: Any, curvature: Any, config: MpcConfig, wheelbase_m: float) -> Any:
    dt = config.step_s
    e_y, e_psi, v, s, dv, a_act = (x[i] for i in range(6))
    accel, steer = u[0], u[1]
    return ca.vertcat(
        e_y + dt * v * ca.sin(e_psi),
        e_psi + dt * (v * ca.tan(steer) / wheelbase_m - v * ca.cos(e_psi) * curvature),
        v + dt * a_act,
        s + dt * dv,
        dv - dt * a_act,
        a_act + dt * (accel - a_act) / config.accel_lag_s,
        accel,
        steer,
    )


def _dynamics_rows(
    program: Stages, k: int, data: ProblemData, config: MpcConfig, rows: EnvelopeConfig
) -> None:
    x, u, x_next = program.xs[k], program.us[k], program.xs[k + 1]
    next_state = _dynamics(x, u, data.curvature[k], config, rows.wheelbase_m)
    for i in range(NX):
        gap = next_state[i] - x_next[i]  # HPIPM's [A B -I] layout ...
        if config.solver is not SolverKind.RTI:
            gap = -gap  # ... fatrop's structure detection wants +I on x_{k+1}
        program.add(gap, 0.0, 0.0, f"dyn{k}_{STATE[i]}")
    if k == 0:
        for i in range(NX):
            program.add(x[i] - data.x0[i], 0.0, 0.0, f"init_{STATE[i]}")


def _rate_rows(program: Stages, k: int, config: MpcConfig) -> None:
    """The first step may jump from the last applied command."""
    x, u = program.xs[k], program.us[k]
    accel, steer, a_prev, d_prev = u[0], u[1], x[6], x[7]
    steer_step = config.steer_rate_max_radps * config.step_s
    program.add(steer - d_prev, -steer_step, steer_step, f"steer_rate{k}")
    if k > 0:
        jerk_step = config.jerk_max_mps3 * config.step_s
        program.add(accel - a_prev, -jerk_step, jerk_step, f"jerk{k}")


def _penalty_rows(
    program: Stages, k: int, data: ProblemData, config: MpcConfig, rows: EnvelopeConfig
) -> None:
    """The cornering penalty's and the path-demand term's slack rows."""
    x, u = program.xs[k], program.us[k]
    v, a_act, corner, path = x[2], x[5], u[5], u[6]
    demand = v**2 * ca.fabs(data.curvature[k])
    shared = config.corner_share * data.friction * rows.gravity_mps2
    program.add(corner - (demand - shared), 0.0, INF, f"corner{k}")
    program.add(path - (a_act**2 + demand**2 - data.path_limit**2), 0.0, INF, f"path{k}")


def _envelope_rows(
    program: Stages, k: int, data: ProblemData, config: MpcConfig, rows: EnvelopeConfig
) -> None:
    """U_safe at stage k: the friction circle hard, the RSS, lateral and profile rows soft."""
    x, u = program.xs[k], program.us[k]
    e_y, e_psi, v, s, dv, a_act = (x[i] for i in range(6))
    accel, steer, slack_lon, slack_left, slack_right, excess = (u[i] for i in (0, 1, 2, 3, 4, 7))
    terms = envelope_terms(
        lateral_offset_m=e_y,
        heading_error_rad=e_psi,
        speed_mps=v,
        gap_m=s,
        lead_speed_mps=ca.fmax(v + dv, 0.0),
        lane_width_m=data.lane_width,
        curvature_ahead_1pm=data.curvature_max[k],
        accel_mps2=a_act,
        steer_rad=steer,
        friction_coeff=data.friction,
        observability=data.observability,
        config=rows,
        ops=CASADI,
    )
    accel_next = a_act + config.step_s * (accel - a_act) / config.accel_lag_s
    program.circle_rows.append(len(program.constraints))
    program.circle_terms.extend([accel_next, terms.lateral_accel_mps2])
    circle = accel_next**2 + terms.lateral_accel_mps2**2 - data.limit**2
    program.add(circle, -INF, 0.0, f"fric{k}")
    program.add(data.lead_flag * (terms.d_lon_m - s) - slack_lon, -INF, 0.0, f"rss{k}")
    program.add(terms.drift_left_m - terms.clearance_left_m - slack_left, -INF, 0.0, f"latL{k}")
    program.add(terms.drift_right_m - terms.clearance_right_m - slack_right, -INF, 0.0, f"latR{k}")
    if config.anticipation:
        # The anticipation profile on x_{k+1} (v_{k+1} = v_k + dt a_act,k), softened.
        v_next = v + config.step_s * a_act
        program.add(v_next - data.speed_limit[k] - excess, -INF, 0.0, f"anticip{k}")


def _stage_cost(
    program: Stages, k: int, data: ProblemData, config: MpcConfig, rows: EnvelopeConfig
) -> None:
    """Squared residuals plus the exact (L1) penalties of stage k."""
    weights = config.weights
    x, u = program.xs[k], program.us[k]
    a_prev, d_prev = x[6], x[7]
    accel, steer, slack_lon, slack_left, slack_right, corner, path, excess = (
        u[i] for i in range(NU)
    )
    program.tracking(x, data, config, rows, 1.0)
    program.square(weights.accel, accel)
    program.square(weights.steer, steer)
    program.square(weights.accel_rate, accel - a_prev)
    program.square(weights.steer_rate, steer - d_prev)
    program.square(weights.corner_quadratic, corner)
    for slack in (slack_lon, slack_left, slack_right, excess):
        program.square(weights.slack_quadratic, slack)
    program.linear_cost.append(
        weights.corner_linear * corner
        + weights.path_demand * path
        + weights.slack_linear * (slack_lon + slack_left + slack_right + excess)
    )


def add_stage(
    program: Stages,
    k: int,
    data: ProblemData,
    config: MpcConfig,
    rows: EnvelopeConfig,
    use_envelope: bool,
) -> None:
    """Stage k's rows and cost terms (the steps of the module docstring)."""
    program.current_stage = k
    # 1. Dynamics (and the initial state), as fatrop expects them.
    _dynamics_rows(program, k, data, config, rows)
    # 2. Rate limits.
    _rate_rows(program, k, config)
    # 3. Cornering penalty and path-demand term as slack constraints (design notes).
    _penalty_rows(program, k, data, config, rows)
    # 4. The envelope: friction circle hard, RSS and lateral rows softened.
    if use_envelope:
        _envelope_rows(program, k, data, config, rows)
    # 5. Stage cost: squared residuals plus the exact (L1) penalties.
    _stage_cost(program, k, data, config, rows)
