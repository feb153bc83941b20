"""Integrating the plant's equations: RK4 at 1 kHz, split where the wheel mode is stiff.

:func:`build_stepper` compiles one control period of the plant (:func:`vlm_case.vehicle.
dynamics.dynamics` under fixed 1 ms steps of RK4, <= 2 ms) into one CasADi function, which is
what makes the plant fast. Each step is split into 4 (or 16) sub-steps where the stiff
wheel-speed mode needs it (below about 8 m/s; see :func:`_plant_substep`).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from vlm_case.validation import ConfigError, require_in_range
from vlm_case.vehicle.config import VehicleConfig
from vlm_case.vehicle.dynamics import dynamics
from vlm_case.vehicle.state import STATE_NAMES


def _clamp_state(state: Any) -> Any:
    """No reversing: speed and wheel speeds stay >= 0 after each integration step."""
    parts = [state[i] for i in range(len(STATE_NAMES))]
    for index in (3, 7, 8):
        parts[index] = ca.fmax(parts[index], 0.0)
    return ca.vertcat(*parts)


WHEEL_STATES = (
    STATE_NAMES.index("front_wheel_speed_radps"),
    STATE_NAMES.index("rear_wheel_speed_radps"),
)

RK4_STIFFNESS_LIMIT = 2.0
"""Largest |lambda| dt a step may take on the stiff wheel mode (RK4 is stable to 2.785)."""

SUBSTEP_CHOICES = (1, 4, 16)
"""How many equal sub-steps a plant step may be split into where the wheel mode is stiff."""


def wheel_stiffness_per_s(state: Any, command: Any, friction: Any, p: VehicleConfig) -> Any:
    """The faster wheel-speed mode's rate, max over the axles of -d(omega_rate)/d(omega).

    About r^2 K_x / (I_w v) with the slip stiffness K_x and the slip speed v floored at
    3 m/s: 5,400 1/s at or below 3 m/s (a time constant of 0.18 ms front, 0.22 ms rear),
    1,600 1/s at 10 m/s.
    """
    rates = dynamics(state, command, friction, p)
    return ca.fmax(*[-ca.jacobian(rates[i], state[i]) for i in WHEEL_STATES])


def _rk4(p: VehicleConfig, dt_s: float, count: int) -> ca.Function:
    """``count`` RK4 steps of ``dt_s`` as one function (state, command, friction) -> state."""
    state = ca.SX.sym("state", len(STATE_NAMES))
    command = ca.SX.sym("command", 2)
    friction = ca.SX.sym("friction")
    rhs = ca.Function("rhs", [state, command, friction], [dynamics(state, command, friction, p)])
    k1 = rhs(state, command, friction)
    k2 = rhs(state + 0.5 * dt_s * k1, command, friction)
    k3 = rhs(state + 0.5 * dt_s * k2, command, friction)
    k4 = rhs(state + dt_s * k3, command, friction)
    next_state = _clamp_state(state + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    one = ca.Function(f"rk4_{count}", [state, command, friction], [next_state])
    if count == 1:
        return one
    x, u, mu = ca.MX.sym("x", len(STATE_NAMES)), ca.MX.sym("u", 2), ca.MX.sym("mu")
    repeated = one.fold(count)(x, ca.repmat(u, 1, count), ca.repmat(mu, 1, count))
    return ca.Function(f"rk4_x{count}", [x, u, mu], [repeated])


def _plant_substep(p: VehicleConfig, dt_s: float, adaptive: bool) -> ca.Function:
    """One plant step of ``dt_s``: RK4, split into sub-steps where the wheel mode is stiff.

    The wheel-speed mode is far faster than the body (see :func:`wheel_stiffness_per_s`):
    one 1 ms RK4 step is linearly unstable on it below about 6 m/s (|lambda| dt 5.4 at the
    3 m/s slip floor) and gets the low-speed slip wrong. Each step therefore measures the
    mode's stiffness at its start and takes 1, 4 or 16 equal RK4 sub-steps, the fewest that
    keep |lambda| dt within :data:`RK4_STIFFNESS_LIMIT`: above about 8 m/s one step, below
    it four (0.25 ms). Only the chosen branch is evaluated.
    """
    if not adaptive:
        return _rk4(p, dt_s, 1)
    choices = [_rk4(p, dt_s / count, count) for count in SUBSTEP_CHOICES]
    state = ca.SX.sym("state", len(STATE_NAMES))
    command = ca.SX.sym("command", 2)
    friction = ca.SX.sym("friction")
    stiffness = wheel_stiffness_per_s(state, command, friction, p) * dt_s
    index = sum(
        (stiffness > RK4_STIFFNESS_LIMIT * count for count in SUBSTEP_CHOICES[:-1]), ca.SX(0)
    )
    choose = ca.Function("substeps", [state, command, friction], [index])
    switch = ca.Function.conditional("wheel_substeps", choices[:-1], choices[-1])
    x, u, mu = ca.MX.sym("x", len(STATE_NAMES)), ca.MX.sym("u", 2), ca.MX.sym("mu")
    return ca.Function("plant_substep", [x, u, mu], [switch(choose(x, u, mu), x, u, mu)])


def build_stepper(
    p: VehicleConfig, dt_s: float, substeps: int, *, adaptive: bool = True
) -> ca.Function:
    """A CasADi function advancing the plant by ``substeps`` steps of ``dt_s``.

    Inputs (state[10], command[2], friction); output the next state. Command and friction
    are held over the whole call (one control period).

    Args:
        p: the vehicle.
        dt_s: the plant step (<= 2 ms).
        substeps: plant steps per call.
        adaptive: split a step where the wheel mode is stiff (see :func:`_plant_substep`);
            False takes plain RK4 steps, stable only for steps well below 0.5 ms (what the
            tests use as a fine-step reference).
    """
    require_in_range("dt_s", dt_s, 0.0, 0.002, low_inclusive=False)
    if substeps < 1:
        raise ConfigError("substeps: must be >= 1")
    one_step = _plant_substep(p, dt_s, adaptive)
    x0 = ca.MX.sym("x0", len(STATE_NAMES))
    u0 = ca.MX.sym("u0", 2)
    mu0 = ca.MX.sym("mu0")
    if substeps > 1:
        result = one_step.fold(substeps)(
            x0, ca.repmat(u0, 1, substeps), ca.repmat(mu0, 1, substeps)
        )
    else:
        result = one_step(x0, u0, mu0)
    return ca.Function(
        "plant_step", [x0, u0, mu0], [result], ["state", "command", "friction"], ["next_state"]
    )
