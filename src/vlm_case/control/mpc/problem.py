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
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from vlm_case.control.mpc.config import MpcConfig, SolverKind
from vlm_case.control.mpc.layout import CONTROL, NU, NX, STATE, ParameterLayout
from vlm_case.control.mpc.rti import RealTimeIteration, RtiStructure, real_time_iteration
from vlm_case.control.mpc.solvers import make_solver, solver_options
from vlm_case.control.mpc.stages import ProblemData, Stages, add_stage
from vlm_case.envelope.config import EnvelopeConfig


@dataclass(frozen=True)
class MpcProblem:
    """A built NLP solver with the bounds and layout needed to call it."""

    solver: ca.Function | RealTimeIteration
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


@functools.lru_cache(maxsize=16)
def shared_problem(
    config: MpcConfig, envelope: EnvelopeConfig, use_envelope: bool, backup: bool = False
) -> MpcProblem:
    """:func:`build_problem`, built once per process for each (config, envelope, flag).

    A sweep builds a fresh controller for every run; building and loading the compiled
    solver each time cost ~0.3 s per problem. Solvers are called one at a time, so
    controllers of the same configuration can share one.
    """
    return build_problem(config, envelope, use_envelope, backup)


def build_problem(
    config: MpcConfig, envelope: EnvelopeConfig, use_envelope: bool, backup: bool = False
) -> MpcProblem:
    """Build the NLP solver for one MPC configuration (see module docstring).

    Args:
        config: horizon, weights, limits and solver.
        envelope: the envelope parameters (smoothed for the solver by ``config``).
        use_envelope: impose U_safe's rows (Base MPC has none).
        backup: the real-time iteration that backs up a failed fatrop or IPOPT solve. It
            keeps CasADi's ``conic`` interface to HPIPM, whose QPs it solved at results
            version 3, so that the converged modes' runs record what they recorded then;
            the ``rti`` mode calls HPIPM directly (:mod:`.hpipm_qp`).
    """
    n = config.horizon_steps
    rows = config.envelope_for_mpc(envelope)
    layout = ParameterLayout(n)
    data = ProblemData.symbols(layout, config, rows)
    # 1. The variables, then each stage's rows and cost terms (stages.add_stage).
    program = Stages.start(config)
    for k in range(n):
        add_stage(program, k, data, config, rows, use_envelope)
    program.tracking(program.xs[n], data, config, rows, config.weights.terminal)
    # 2. The cost: the sum of squared residuals (kept for the RTI's Gauss-Newton Hessian)
    #    plus the linear penalties.
    residual = ca.vertcat(*program.residuals)
    cost = ca.sumsqr(residual) + ca.sum1(ca.vertcat(*program.linear_cost))
    nlp = {
        "x": ca.vertcat(*program.variables),
        "f": cost,
        "g": ca.vertcat(*program.constraints),
        "p": data.p,
    }
    # 3. The solver for the configured mode, compiled where it can be.
    circle = None
    if program.circle_rows:
        circle = (program.circle_rows, ca.vertcat(*program.circle_terms))
    solver: ca.Function | RealTimeIteration
    if config.solver is SolverKind.RTI:
        linear = ca.sum1(ca.vertcat(*program.linear_cost))
        structure = RtiStructure(
            nlp["x"],
            nlp["p"],
            residual,
            linear,
            nlp["g"],
            program.stage_rows,
            circle,
            tuple(program.names),
            tuple(program.stages),
            np.asarray(program.lbx),
            np.asarray(program.ubx),
        )
        solver = real_time_iteration(config, structure, direct=not backup)
        compiled = solver.compiled
    else:
        plugin, options = solver_options(config, program.equality)
        solver, compiled = make_solver(nlp, plugin, options, config.compile_mode)
    return MpcProblem(
        solver=solver,
        lbx=np.asarray(program.lbx),
        ubx=np.asarray(program.ubx),
        lbg=np.asarray(program.lbg),
        ubg=np.asarray(program.ubg),
        layout=layout,
        n_variables=len(program.lbx),
        constraint_names=tuple(program.names),
        constraint_stages=tuple(program.stages),
        compiled=compiled,
    )
