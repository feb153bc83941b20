"""Parameters of the MPC: horizon, weights, limits, solver; the variants' flags (the choices
behind them: docs/design.md, "What a prototype of the loop taught").

Readable without CasADi (the configuration tree and the controller registry import it).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

from vlm_case.codegen import CompileMode
from vlm_case.envelope.config import EnvelopeConfig, SmoothingConfig
from vlm_case.validation import (
    ConfigError,
    count,
    flag,
    negative,
    non_negative,
    positive,
    settings,
    within,
)


class SolverKind(enum.StrEnum):
    """How the nonlinear program is solved."""

    FATROP = "fatrop"  # structure-exploiting interior point, to convergence
    RTI = "rti"  # one SQP step per control step, the QP solved by HPIPM (the default)
    IPOPT = "ipopt"  # interior point to convergence, warm-started: the reference


@settings
class MpcWeightsConfig:
    """Cost weights (lane keeping 20, a strong cornering penalty, terminal weight 1: see
    docs/design.md, "What a prototype of the loop taught")."""

    lateral_offset: float = non_negative(20.0)
    heading_error: float = non_negative(5.0)
    speed: float = non_negative(0.5)
    spacing: float = non_negative(0.1)
    accel: float = non_negative(0.5)
    steer: float = non_negative(5.0)
    accel_rate: float = non_negative(2.0)
    steer_rate: float = non_negative(200.0)
    corner_quadratic: float = non_negative(100.0)
    corner_linear: float = non_negative(1000.0)
    path_demand: float = non_negative(1000.0)
    slack_linear: float = non_negative(1000.0)
    slack_quadratic: float = non_negative(100.0)
    terminal: float = non_negative(1.0)


@settings
class MpcConfig:
    """The settings every MPC variant shares (the variants differ only in :class:`VariantFlags`).

    Attributes:
        horizon_steps: N.
        step_s: discretisation step (N * step_s previews 4 s; 100 m at 90 km/h).
        nominal_friction: mu assumed when friction is not adapted (Base, Fixed-Envelope,
            visibility-only).
        nominal_observability: o_f assumed when visibility is not adapted.
        corner_share: eta, share of mu g the cornering penalty leaves to lateral demand.
        path_demand_tolerance: the path-demand penalty starts this fraction above the friction
            circle's radius. At 0 it would repeat the hard circle exactly on a straight (with
            step = lag, ``a_act`` at k+1 is the ``a`` the circle bounds at k): two parallel
            active constraints whenever the car accelerates or brakes at the limit, which
            stalls the interior point (on the ``bench mpc`` replay 68 of 1,180 fatrop solves
            hit the iteration cap at 0, 7 at 0.05). In a curve the term still acts on the
            under-steer it exists for: demand above the circle by more than this fraction.
        accel_min_mps2, accel_max_mps2, steer_max_rad: actuator bounds (hard).
        jerk_max_mps3, steer_rate_max_radps: rate limits between planned steps (hard).
        accel_lag_s: first-order actuator lag modelled in the prediction; in the
            configuration tree it is derived from the vehicle's ``accel_time_constant_s``.
        standstill_spacing_m, time_headway_s: d_h and tau_h of the desired spacing.
        follow_range_m: spacing is tracked only while the gap is below this.
        solver: rti (default: one SQP iteration per step, its QP solved by HPIPM called
            directly), fatrop (converged) or ipopt (the reference). The evidence for the
            default is in docs/design.md, "Solvers".
        max_iterations, tolerance, mu_init: solver settings (fatrop and IPOPT; tolerance is
            the scaled NLP error, 1e-4: one more digit costs ~2 iterations per solve and moves
            the applied action by less than the plant's actuator noise).
        qp_max_iterations, qp_mode: HPIPM's iteration cap and mode (speed_abs, speed,
            balance, robust) for the real-time iteration's QP. Through CasADi's conic
            interface (fatrop's backup) a QP stopped by the cap leaves the step's
            initial-state rows unmet and the braking fallback acts: on the ``bench mpc``
            replay a cap of 15 gave 10 such fallbacks in 1,296 steps, 30 none. Called
            directly (the rti mode) the initial state holds exactly; 13 QPs reach the cap.
        rti_circle_weight_cap: 0 (default) keeps the RTI Hessian to the cost's Gauss-Newton
            term. A positive value adds the friction circle's curvature in generalised
            Gauss-Newton form, each circle row weighted by its multiplier capped at this
            value (converged multipliers stay below 4.4e3, p99 77, on the bench replay, but
            an inexact real-time QP returned 1e6, which made the next QP fail; caps 1e3 /
            1e2 / 10 gave 184 / 24 / 0 fallbacks there). With it, RTI repeated on a fixed
            snow problem converges instead of cycling, but in closed loop it drove Town03
            N3 at 60 km/h worse (min clearance 0.27 m without the dual shift, a lane
            departure with it, against 0.56 m without the term), so it is off by default.
        time_budget_s: a solve slower than this is reported as over budget.
        solve_time_limit_s: IPOPT stops a solve after this wall time (it then falls back
            like any failed solve). fatrop has no clock: it and the RTI mode are bounded by
            their iteration caps, and every solve is bounded by the finite, physically
            plausible problem data the controller checks before calling a solver.
        enforce_time_budget: apply the fallback instead of an over-budget solution (its plan is
            kept as the next warm start). Off by default: wall time would make a simulated run
            depend on the machine's speed, and runs must be reproducible for their seed.
        braking_floor_mps2: the braking floor of the envelope rows in the solver. The monitor
            keeps the envelope's own (0.1 m/s^2); in the solver a higher floor bounds d_lon's
            growth (v^2 / 2b) in predicted states that are already past the friction limit
            of a curve ahead, which otherwise swamps the cost and stalls the solver.
        compile_mode: compile the NLP's functions with the system C compiler (auto: when one is
            found). Solves are ~1.5x faster; the first build of each problem takes ~10 s and
            is cached on disk (:mod:`vlm_case.codegen`).
        rti_backup: when fatrop or IPOPT fails, try one real-time iteration of the same
            problem before the braking fallback.
        anticipation: with the envelope, keep every predicted speed under the curve-speed
            profile of :mod:`vlm_case.envelope.anticipation` (softened like the RSS rows, at
            the slack weights), so that the plan can reach every curve of the preview at
            its friction limit, not only those within the horizon.
        smoothing: widths of the smooth max/abs inside the envelope rows.
        weights: the cost weights.
    """

    horizon_steps: int = count(20, 2)
    step_s: float = positive(0.2)
    nominal_friction: float = within(0.8, 0.0, 1.0, low_inclusive=False)
    nominal_observability: float = within(1.0, 0.0, 1.0)
    corner_share: float = within(0.7, 0.0, 1.0, low_inclusive=False)
    path_demand_tolerance: float = within(0.05, 0.0, 1.0)
    accel_min_mps2: float = negative(-8.0)
    accel_max_mps2: float = positive(3.0)
    steer_max_rad: float = positive(0.5)
    jerk_max_mps3: float = positive(10.0)
    steer_rate_max_radps: float = positive(0.5)
    accel_lag_s: float = positive(0.2)
    standstill_spacing_m: float = non_negative(5.0)
    time_headway_s: float = non_negative(1.2)
    follow_range_m: float = positive(80.0)
    solver: SolverKind = SolverKind.RTI
    max_iterations: int = count(30, 1)
    qp_max_iterations: int = count(30, 1)
    qp_mode: str = "speed"
    rti_circle_weight_cap: float = non_negative(0.0)
    tolerance: float = positive(1e-4)
    mu_init: float = positive(1e-2)
    time_budget_s: float = positive(0.05)
    solve_time_limit_s: float = positive(1.0)
    enforce_time_budget: bool = flag(False)
    rti_backup: bool = flag(True)
    braking_floor_mps2: float = positive(0.5)
    compile_mode: CompileMode = CompileMode.AUTO
    anticipation: bool = flag(True)
    smoothing: SmoothingConfig = field(
        default_factory=lambda: SmoothingConfig(speed_mps=0.5, trig=0.02, accel_mps2=0.5)
    )
    weights: MpcWeightsConfig = field(default_factory=MpcWeightsConfig)

    def __post_init__(self) -> None:
        if self.qp_mode not in ("speed_abs", "speed", "balance", "robust"):
            raise ConfigError(f"qp_mode: {self.qp_mode!r} is not speed_abs, speed, balance, robust")
        if not isinstance(self.solver, SolverKind):
            raise ConfigError(f"solver: expected one of {', '.join(SolverKind)}")
        if not isinstance(self.compile_mode, CompileMode):
            raise ConfigError(f"compile_mode: expected one of {', '.join(CompileMode)}")

    def envelope_for_mpc(self, envelope: EnvelopeConfig) -> EnvelopeConfig:
        """The envelope as the solver's rows use it: smoothed, with the solver's braking floor."""
        return replace(
            envelope,
            smoothing=self.smoothing,
            braking_floor_mps2=max(envelope.braking_floor_mps2, self.braking_floor_mps2),
        )


@dataclass(frozen=True, slots=True)
class VariantFlags:
    """What makes an MPC variant: whether it has the envelope, and which parameters it adapts.

    Attributes:
        use_envelope: impose U_safe (friction circle hard, RSS and lateral rows soft).
        adapt_friction: plan with the context's mu (else ``MpcConfig.nominal_friction``).
        adapt_visibility: plan with the context's o_f (else ``nominal_observability``).
    """

    use_envelope: bool
    adapt_friction: bool
    adapt_visibility: bool


VARIANTS: dict[str, VariantFlags] = {
    # The proposed controller: the envelope with the context's mu and o_f.
    "case-mpc": VariantFlags(use_envelope=True, adapt_friction=True, adapt_visibility=True),
    # No envelope; cornering penalty and spacing at nominal mu = 0.8, o_f = 1.
    "base-mpc": VariantFlags(use_envelope=False, adapt_friction=False, adapt_visibility=False),
    # The full envelope frozen at mu = 0.8, o_f = 1.
    "fixed-envelope-mpc": VariantFlags(
        use_envelope=True, adapt_friction=False, adapt_visibility=False
    ),
    # Ablations: adapt one parameter, freeze the other at nominal.
    "friction-only-mpc": VariantFlags(
        use_envelope=True, adapt_friction=True, adapt_visibility=False
    ),
    "visibility-only-mpc": VariantFlags(
        use_envelope=True, adapt_friction=False, adapt_visibility=True
    ),
}
"""Variant name -> the flags that make it."""
