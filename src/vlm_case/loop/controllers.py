"""Controllers by name, as the command line and the experiment runner ask for them."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from vlm_case.control.base import Controller
from vlm_case.control.filtered import SafetyFilteredController
from vlm_case.control.pure_pursuit import PurePursuitController
from vlm_case.loop.settings import EpisodeConfig
from vlm_case.validation import InvalidInputError

if TYPE_CHECKING:
    from vlm_case.sim.route import Route

ControllerFactory = Callable[["Route", EpisodeConfig, str | None], Controller]


MPC_VARIANT_NAMES = (
    "case-mpc",
    "base-mpc",
    "fixed-envelope-mpc",
    "friction-only-mpc",
    "visibility-only-mpc",
)
"""The MPC variants (``vlm_case.control.mpc.variants.VARIANTS``, named here without CasADi)."""


def _mpc_factory(variant: str) -> ControllerFactory:
    def build(route: Route, episode: EpisodeConfig, solver: str | None) -> Controller:
        del route, episode
        from vlm_case.control.mpc.config import MpcConfig, SolverKind  # loads CasADi
        from vlm_case.control.mpc.variants import make_mpc

        config = MpcConfig() if solver is None else MpcConfig(solver=SolverKind(solver))
        return make_mpc(variant, config)

    return build


def _pure_pursuit(route: Route, episode: EpisodeConfig, solver: str | None) -> Controller:
    if solver is not None:
        raise InvalidInputError("pure-pursuit has no solver to choose")
    return PurePursuitController(route, period_s=episode.control_period_s)


def _filtered_pure_pursuit(route: Route, episode: EpisodeConfig, solver: str | None) -> Controller:
    return SafetyFilteredController(_pure_pursuit(route, episode, solver))


def _vlm_mpc(route: Route, episode: EpisodeConfig, solver: str | None) -> Controller:
    del episode
    if solver is not None:
        raise InvalidInputError("vlm-mpc solves its QP with OSQP; it has no solver to choose")
    from vlm_case.control.vlm_mpc import VlmMpcController  # loads CasADi

    return VlmMpcController(route)


CONTROLLERS: dict[str, ControllerFactory] = {
    "pure-pursuit": _pure_pursuit,
    "vlm-mpc": _vlm_mpc,
    "pure-pursuit+filter": _filtered_pure_pursuit,
    **{name: _mpc_factory(name) for name in MPC_VARIANT_NAMES},
}
"""Known controllers by name."""


SOLVERS = ("fatrop", "rti", "ipopt")
"""Solver modes of the MPC controllers."""


def build_controller(
    name: str, route: Route, episode: EpisodeConfig, solver: str | None = None
) -> Controller:
    """A fresh controller for one course, by name (``solver`` picks the MPC's solver)."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise InvalidInputError(
            f"unknown controller {name!r}; known: {', '.join(sorted(CONTROLLERS))}"
        ) from None
    return factory(route, episode, solver)
