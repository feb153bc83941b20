"""The ``controller`` section of the configuration tree: which controller drives, and the
settings of each (in the ``config`` module of each controller's subpackage: ``mpc``,
``vlm_mpc``, ``pure_pursuit``). :mod:`vlm_case.control.registry` builds a
controller from it.
"""

from __future__ import annotations

from dataclasses import field

from vlm_case.control.mpc.config import VARIANTS, MpcConfig, SolverKind
from vlm_case.control.pure_pursuit.config import PurePursuitConfig
from vlm_case.control.vlm_mpc.config import VlmMpcConfig
from vlm_case.validation import ConfigError, settings

MPC_CONTROLLERS = frozenset(VARIANTS)
"""The controllers that solve the MPC (and so have a solver to choose)."""

CONTROLLER_NAMES: tuple[str, ...] = ("pure-pursuit", "vlm-mpc", "pure-pursuit+filter", *VARIANTS)
"""The controllers a configuration may name (built by :mod:`vlm_case.control.registry`)."""

SOLVERS = tuple(kind.value for kind in SolverKind)
"""Solver modes of the MPC controllers."""


@settings
class ControllerConfig:
    """Which controller drives, and the settings of each.

    Attributes:
        name: one of :data:`CONTROLLER_NAMES` (the MPC variants, VLM-MPC, pure pursuit with or
            without the safety filter).
        mpc: the MPC variants' shared settings, the solver (``mpc.solver``) included.
        pure_pursuit: the reference controller's gains (also the filtered one's).
        vlm_mpc: VLM-MPC's settings.
    """

    name: str = "pure-pursuit"
    mpc: MpcConfig = field(default_factory=MpcConfig)
    pure_pursuit: PurePursuitConfig = field(default_factory=PurePursuitConfig)
    vlm_mpc: VlmMpcConfig = field(default_factory=VlmMpcConfig)

    def __post_init__(self) -> None:
        if self.name not in CONTROLLER_NAMES:
            known = ", ".join(sorted(CONTROLLER_NAMES))
            raise ConfigError(f"name: unknown controller {self.name!r}; known: {known}")

    @property
    def solver(self) -> str | None:
        """The MPC's solver mode, or None for a controller without one."""
        return str(self.mpc.solver) if self.name in MPC_CONTROLLERS else None
