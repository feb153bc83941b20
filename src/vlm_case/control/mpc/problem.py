"""The MPC's nonlinear program, written stage by stage for fatrop's structure detection.

Prediction model: the paper's kinematic bicycle in the lane frame (Eq. 16) with the actuator lag
as a state (docs/design.md, "What a prototype of the loop taught"), discretised by forward Euler
at ``step_s``:

    e_y+   = e_y + dt v sin(e_psi)
    e_psi+ = e_psi + dt (v tan(delta) / L - v cos(e_psi) kappa_k)
    v+     = v + dt a_act          s+  = s + dt dv          dv+ = dv - dt a_act
    a_act+ = a_act + dt (a - a_act) / T
    a_prev+ = a,  delta_prev+ = delta         (for the rate terms)

Decision variables, stage by stage: ``x_k = [e_y, e_psi, v, s, dv, a_act, a_prev, delta_prev]``
and ``u_k = [a, delta, slack_lon, slack_left, slack_right, corner_excess, path_excess]``; the
last five are slacks that turn max(0, .) penalties into smooth constraints. Constraints per
stage, in order: the dynamics ``x_{k+1} - F(x_k, u_k) = 0`` (sign flipped for HPIPM; the
initial state at k = 0), the
rate limits, the cornering and path-demand slacks, and, with the envelope on, the hard friction
circle and the softened RSS and lateral rows (the same :func:`envelope_terms` as the monitor).
Each row is named after its kind and stage (``dyn3_v``, ``fric3``, ``rss3``); the row sets the
controller reads are derived from those names. The solver options and the compiled libraries
are in :mod:`vlm_case.control.mpc.solvers`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from vlm_case.casadi_ops import CASADI
from vlm_case.control.mpc.config import MpcConfig, SolverKind
from vlm_case.control.mpc.layout import CONTROL, NU, NX, SCALARS, STATE, ParameterLayout
from vlm_case.control.mpc.solvers import make_solver, solver_options
from vlm_case.envelope.config import EnvelopeConfig
from vlm_case.envelope.envelope import envelope_terms
from vlm_case.envelope.longitudinal import observability_margin_m


@dataclass(frozen=True)
class MpcProblem:
    """A built NLP solver with the bounds and layout needed to call it."""

    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    layout: ParameterLayout
    n_variables: int
    constraint_names: tuple[str, ...]
    constraint_stages: tuple[int, ...]
    compiled: bool

    # The row sets below are read on every solve: computed once per problem.
    @cached_property
    def dynamics_rows(self) -> np.ndarray:
        """Indices of the dynamics (gap-closing) rows."""
        return np.array(
            [i for i, name in enumerate(self.constraint_names) if name.startswith("dyn")],
            dtype=np.intp,
        )

    @cached_property
    def rti_checked_rows(self) -> np.ndarray:
        """Rows a real-time iteration's first action must satisfy: initial state, steer rate."""
        return np.array(
            [
                i
                for i, name in enumerate(self.constraint_names)
                if name.startswith("init") or name == "steer_rate0"
            ],
            dtype=np.intp,
        )

    @cached_property
    def hard_rows(self) -> np.ndarray:
        """Indices of the constraints that must hold (not the slackened envelope rows)."""
        soft = ("rss", "latL", "latR", "corner", "path", "anticip")
        return np.array(
            [i for i, name in enumerate(self.constraint_names) if not name.startswith(soft)],
            dtype=np.intp,
        )

    @cached_property
    def first_stage_rows(self) -> np.ndarray:
        """Stage-0 rows other than dynamics and the initial state (the first action's)."""
        return np.array(
            [
                i
                for i, (name, stage) in enumerate(
                    zip(self.constraint_names, self.constraint_stages, strict=True)
                )
                if stage == 0 and not name.startswith(("dyn", "init"))
            ],
            dtype=np.intp,
        )

    @cached_property
    def speed_indices(self) -> np.ndarray:
        """Indices of the planned speeds v_1 .. v_N in the decision vector."""
        stride = NX + NU
        return np.arange(1, self.layout.horizon + 1) * stride + STATE.index("v")

    @cached_property
    def slack_indices(self) -> np.ndarray:
        """Indices of the envelope rows' slacks (RSS, lateral, anticipation) of every stage."""
        stride = NX + NU
        stages = np.arange(self.layout.horizon)[:, None] * stride + NX
        names = ("slack_lon", "slack_left", "slack_right", "speed_excess")
        columns = [CONTROL.index(name) for name in names]
        return np.asarray(stages + np.array(columns)[None, :]).ravel()

    @cached_property
    def shifted_rows(self) -> np.ndarray:
        """For each constraint row, the same row one stage later (itself at the last stage).

        Shifting a solution's constraint multipliers with this index moves them with the
        shifted primal warm start, so each stage starts from its successor's duals.
        """
        later: dict[tuple[str, int], int] = {}
        bases = []
        for index, (name, stage) in enumerate(
            zip(self.constraint_names, self.constraint_stages, strict=True)
        ):
            base = (
                name.removesuffix(str(stage))
                if not name.startswith("dyn")
                else name.split("_", 1)[1]
            )
            bases.append(base)
            later[(base, stage)] = index
        return np.array(
            [
                later.get((base, stage + 1), index)
                for index, (base, stage) in enumerate(
                    zip(bases, self.constraint_stages, strict=True)
                )
            ],
            dtype=np.intp,
        )

    def shift_stages(self, values: np.ndarray) -> np.ndarray:
        """A per-variable vector (solution or bound multipliers) moved one stage on.

        Stage k takes stage k+1's values; the last stage keeps its own (repeated).
        """
        stride = NX + NU
        return np.concatenate([values[stride:], values[-stride:]])[: self.n_variables]

    def stage_slice(self, k: int) -> slice:
        """Indices of [x_k, u_k] (or x_N) in the decision vector."""
        start = k * (NX + NU)
        return slice(start, start + (NX + NU if k < self.layout.horizon else NX))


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


@functools.lru_cache(maxsize=16)
def shared_problem(config: MpcConfig, envelope: EnvelopeConfig, use_envelope: bool) -> MpcProblem:
    """:func:`build_problem`, built once per process for each (config, envelope, flag).

    A sweep builds a fresh controller for every run; building and loading the compiled
    solver each time cost ~0.3 s per problem. Solvers are called one at a time, so
    controllers of the same configuration can share one.
    """
    return build_problem(config, envelope, use_envelope)


def build_problem(config: MpcConfig, envelope: EnvelopeConfig, use_envelope: bool) -> MpcProblem:
    """Build the NLP solver for one MPC configuration (see module docstring).

    Args:
        config: horizon, weights, limits and solver.
        envelope: the envelope parameters (smoothed for the solver by ``config``).
        use_envelope: impose U_safe's rows (Base MPC has none).
    """
    n = config.horizon_steps
    weights = config.weights
    rows = config.envelope_for_mpc(envelope)
    layout = ParameterLayout(n)
    p = ca.SX.sym("p", layout.size)
    x0 = p[:NX]
    curvature = p[NX : NX + n]
    curvature_max = p[NX + n : NX + 2 * n]
    speed_limit = p[layout.speed_limits]
    friction, observability, speed_ref, lead_flag, follow_flag, lane_width = (
        p[layout.scalar(name)] for name in SCALARS
    )
    limit = rows.friction_margin * friction * rows.gravity_mps2
    path_limit = (1.0 + config.path_demand_tolerance) * limit

    xs = [ca.SX.sym(f"x{k}", NX) for k in range(n + 1)]
    us = [ca.SX.sym(f"u{k}", NU) for k in range(n)]
    variables: list[Any] = []
    lbx: list[float] = []
    ubx: list[float] = []
    inf = float("inf")
    u_low = [config.accel_min_mps2, -config.steer_max_rad, *[0.0] * (NU - 2)]
    u_high = [config.accel_max_mps2, config.steer_max_rad, *[inf] * (NU - 2)]
    for k in range(n + 1):
        variables.append(xs[k])
        lbx += [-inf] * NX
        ubx += [inf] * NX
        if k < n:
            variables.append(us[k])
            lbx += u_low
            ubx += u_high

    constraints: list[Any] = []
    lbg: list[float] = []
    ubg: list[float] = []
    equality: list[bool] = []
    names: list[str] = []
    stages: list[int] = []
    stage_rows = [0] * (n + 1)  # non-dynamics rows per stage (HPIPM's ng)
    current_stage = 0

    def add(expr: Any, low: float, high: float, name: str) -> None:
        constraints.append(expr)
        lbg.append(low)
        ubg.append(high)
        equality.append(low == high)
        names.append(name)
        stages.append(current_stage)
        if not name.startswith("dyn"):
            stage_rows[current_stage] += 1

    def spacing_target(v: Any) -> Any:
        margin = observability_margin_m(v, observability, rows, CASADI)
        return config.standstill_spacing_m + config.time_headway_s * v + margin

    # The cost is sum(r_i^2) + linear slack terms; the residuals r_i = sqrt(w_i) e_i are
    # kept so that the RTI mode can use the Gauss-Newton Hessian 2 J_r^T J_r.
    residuals: list[Any] = []
    linear_cost: list[Any] = []
    # The friction circle is a sum of squares too: its rows and terms let the RTI Hessian
    # carry the circle's curvature in Gauss-Newton form (see _solver_options).
    circle_rows: list[int] = []
    circle_terms: list[Any] = []

    def square(weight: float, error: Any, flag: Any = 1.0) -> None:
        residuals.append(flag * math.sqrt(weight) * error)

    def tracking(x: Any, scale: float = 1.0) -> None:
        e_y, e_psi, v, s = x[0], x[1], x[2], x[3]
        square(scale * weights.lateral_offset, e_y)
        square(scale * weights.heading_error, e_psi)
        square(scale * weights.speed, v - speed_ref)
        square(scale * weights.spacing, s - spacing_target(v), follow_flag)

    for k in range(n):
        current_stage = k
        x, u = xs[k], us[k]
        e_y, e_psi, v, s, dv, a_act, a_prev, d_prev = (x[i] for i in range(NX))
        accel, steer, slack_lon, slack_left, slack_right, corner, path, excess = (
            u[i] for i in range(NU)
        )
        # 1. Dynamics (and the initial state), as fatrop expects them.
        next_state = _dynamics(x, u, curvature[k], config, rows.wheelbase_m)
        for i in range(NX):
            gap = next_state[i] - xs[k + 1][i]  # HPIPM's [A B -I] layout ...
            if config.solver is not SolverKind.RTI:
                gap = -gap  # ... fatrop's structure detection wants +I on x_{k+1}
            add(gap, 0.0, 0.0, f"dyn{k}_{STATE[i]}")
        if k == 0:
            for i in range(NX):
                add(x[i] - x0[i], 0.0, 0.0, f"init_{STATE[i]}")
        # 2. Rate limits (the first step may jump from the last applied command).
        add(
            steer - d_prev,
            -config.steer_rate_max_radps * config.step_s,
            config.steer_rate_max_radps * config.step_s,
            f"steer_rate{k}",
        )
        if k > 0:
            add(
                accel - a_prev,
                -config.jerk_max_mps3 * config.step_s,
                config.jerk_max_mps3 * config.step_s,
                f"jerk{k}",
            )
        # 3. Cornering penalty and path-demand term as slack constraints (design notes).
        demand = v**2 * ca.fabs(curvature[k])
        add(
            corner - (demand - config.corner_share * friction * rows.gravity_mps2),
            0.0,
            inf,
            f"corner{k}",
        )
        add(path - (a_act**2 + demand**2 - path_limit**2), 0.0, inf, f"path{k}")
        # 4. The envelope: friction circle hard, RSS and lateral rows softened.
        if use_envelope:
            terms = envelope_terms(
                lateral_offset_m=e_y,
                heading_error_rad=e_psi,
                speed_mps=v,
                gap_m=s,
                lead_speed_mps=ca.fmax(v + dv, 0.0),
                lane_width_m=lane_width,
                curvature_ahead_1pm=curvature_max[k],
                accel_mps2=a_act,
                steer_rad=steer,
                friction_coeff=friction,
                observability=observability,
                config=rows,
                ops=CASADI,
            )
            accel_next = a_act + config.step_s * (accel - a_act) / config.accel_lag_s
            circle_rows.append(len(constraints))
            circle_terms.extend([accel_next, terms.lateral_accel_mps2])
            add(accel_next**2 + terms.lateral_accel_mps2**2 - limit**2, -inf, 0.0, f"fric{k}")
            add(lead_flag * (terms.d_lon_m - s) - slack_lon, -inf, 0.0, f"rss{k}")
            add(terms.drift_left_m - terms.clearance_left_m - slack_left, -inf, 0.0, f"latL{k}")
            add(terms.drift_right_m - terms.clearance_right_m - slack_right, -inf, 0.0, f"latR{k}")
            if config.anticipation:
                # The anticipation profile on x_{k+1} (v_{k+1} = v_k + dt a_act,k), softened.
                v_next = v + config.step_s * a_act
                add(v_next - speed_limit[k] - excess, -inf, 0.0, f"anticip{k}")
        # 5. Stage cost: squared residuals plus the exact (L1) penalties.
        tracking(x)
        square(weights.accel, accel)
        square(weights.steer, steer)
        square(weights.accel_rate, accel - a_prev)
        square(weights.steer_rate, steer - d_prev)
        square(weights.corner_quadratic, corner)
        for slack in (slack_lon, slack_left, slack_right, excess):
            square(weights.slack_quadratic, slack)
        linear_cost.append(
            weights.corner_linear * corner
            + weights.path_demand * path
            + weights.slack_linear * (slack_lon + slack_left + slack_right + excess)
        )
    tracking(xs[n], weights.terminal)
    residual = ca.vertcat(*residuals)
    cost = ca.sumsqr(residual) + ca.sum1(ca.vertcat(*linear_cost))

    nlp = {"x": ca.vertcat(*variables), "f": cost, "g": ca.vertcat(*constraints), "p": p}
    circle = (circle_rows, ca.vertcat(*circle_terms)) if circle_rows else None
    plugin, options = solver_options(config, equality, stage_rows, residual, circle, nlp)
    solver, compiled = make_solver(nlp, plugin, options, config.compile_mode)
    return MpcProblem(
        solver=solver,
        lbx=np.asarray(lbx),
        ubx=np.asarray(ubx),
        lbg=np.asarray(lbg),
        ubg=np.asarray(ubg),
        layout=layout,
        n_variables=len(lbx),
        constraint_names=tuple(names),
        constraint_stages=tuple(stages),
        compiled=compiled,
    )
