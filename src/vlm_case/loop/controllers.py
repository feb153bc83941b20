"""The controller section of the configuration tree, and controllers built from it by name.

``ControllerConfig.name`` picks the controller; its sub-sections hold every controller's
settings (only the named one's are used). The registry below builds a controller from the
resolved configuration, so the envelope, vehicle limits and MPC settings it drives with are
exactly those the run saves. CasADi loads only when an MPC is built.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from vlm_case.control.base import Controller
from vlm_case.control.filtered import SafetyFilteredController
from vlm_case.control.mpc.config import VARIANTS, MpcConfig, SolverKind
from vlm_case.control.pure_pursuit import PurePursuitController, PurePursuitParameters
from vlm_case.control.vlm_mpc.config import VlmMpcConfig
from vlm_case.validation import ConfigError

if TYPE_CHECKING:
    from vlm_case.config import VlmCaseConfig
    from vlm_case.sim.route import Route

ControllerFactory = Callable[["VlmCaseConfig", "Route"], Controller]


def _mpc_factory(variant: str) -> ControllerFactory:
    def build(config: VlmCaseConfig, route: Route) -> Controller:
        del route
        from vlm_case.control.mpc.variants import make_mpc  # loads CasADi

        return make_mpc(variant, config.controller.mpc, config.envelope)

    return build


def _pure_pursuit(config: VlmCaseConfig, route: Route) -> Controller:
    return PurePursuitController(
        route, config.controller.pure_pursuit, period_s=config.loop.control_period_s
    )


def _filtered_pure_pursuit(config: VlmCaseConfig, route: Route) -> Controller:
    return SafetyFilteredController(
        _pure_pursuit(config, route),
        config.envelope,
        config.vehicle.steer_max_rad,
        config.vehicle.accel_time_constant_s,
    )


def _vlm_mpc(config: VlmCaseConfig, route: Route) -> Controller:
    from vlm_case.control.vlm_mpc.controller import VlmMpcController  # loads CasADi

    return VlmMpcController(route, config.controller.vlm_mpc)


CONTROLLERS: dict[str, ControllerFactory] = {
    "pure-pursuit": _pure_pursuit,
    "vlm-mpc": _vlm_mpc,
    "pure-pursuit+filter": _filtered_pure_pursuit,
    **{name: _mpc_factory(name) for name in VARIANTS},
}
"""Known controllers by name."""

MPC_CONTROLLERS = frozenset(VARIANTS)
"""The controllers that solve the MPC (and so have a solver to choose)."""

SOLVERS = tuple(kind.value for kind in SolverKind)
"""Solver modes of the MPC controllers."""


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Which controller drives, and the settings of each.

    Attributes:
        name: one of :data:`CONTROLLERS` (the MPC variants, VLM-MPC, pure pursuit with or
            without the safety filter).
        mpc: the MPC variants' shared settings, the solver (``mpc.solver``) included.
        pure_pursuit: the reference controller's gains (also the filtered one's).
        vlm_mpc: VLM-MPC's settings.
    """

    name: str = "pure-pursuit"
    mpc: MpcConfig = field(default_factory=MpcConfig)
    pure_pursuit: PurePursuitParameters = field(default_factory=PurePursuitParameters)
    vlm_mpc: VlmMpcConfig = field(default_factory=VlmMpcConfig)

    def __post_init__(self) -> None:
        if self.name not in CONTROLLERS:
            raise ConfigError(
                f"name: unknown controller {self.name!r}; known: {', '.join(sorted(CONTROLLERS))}"
            )

    @property
    def solver(self) -> str | None:
        """The MPC's solver mode, or None for a controller without one."""
        return str(self.mpc.solver) if self.name in MPC_CONTROLLERS else None


def build_controller(config: VlmCaseConfig, route: Route) -> Controller:
    """A fresh controller for one course, as ``config.controller`` names and configures it."""
    return CONTROLLERS[config.controller.name](config, route)
