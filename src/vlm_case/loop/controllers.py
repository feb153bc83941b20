"""Controllers by name, as the command line and the experiment runner ask for them."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from vlm_case.control.base import Controller
from vlm_case.control.pure_pursuit import PurePursuitController
from vlm_case.loop.settings import EpisodeConfig
from vlm_case.validation import InvalidInputError

if TYPE_CHECKING:
    from vlm_case.sim.route import Route

ControllerFactory = Callable[["Route", EpisodeConfig], Controller]


def _mpc_factory(variant: str) -> ControllerFactory:
    def build(route: Route, episode: EpisodeConfig) -> Controller:
        del route, episode
        from vlm_case.control.mpc.variants import make_mpc  # loads CasADi

        return make_mpc(variant)

    return build


CONTROLLERS: dict[str, ControllerFactory] = {
    "pure-pursuit": lambda route, episode: PurePursuitController(
        route, period_s=episode.control_period_s
    ),
    **{
        name: _mpc_factory(name)
        for name in (
            "case-mpc",
            "base-mpc",
            "fixed-envelope-mpc",
            "friction-only-mpc",
            "visibility-only-mpc",
        )
    },
}
"""Known controllers by name."""


def build_controller(name: str, route: Route, episode: EpisodeConfig) -> Controller:
    """A fresh controller for one course, by name."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise InvalidInputError(
            f"unknown controller {name!r}; known: {', '.join(sorted(CONTROLLERS))}"
        ) from None
    return factory(route, episode)
