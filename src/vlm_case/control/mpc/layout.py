"""Where everything sits in the MPC's NLP: the stage variables and the parameter vector.

Decision variables, stage by stage: ``x_k = [e_y, e_psi, v, s, dv, a_act, a_prev,
delta_prev]`` and ``u_k = [a, delta, slack_lon, slack_left, slack_right, corner_excess,
path_excess, speed_excess]`` (x_N has no u). The parameter vector holds the initial state,
the curvature at each stage, the largest curvature within each stage's stopping distance,
the anticipation speed limit of the states x_1 .. x_N, then theta, the speed reference, the
lead and follow flags and the lane width.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NX = 8
NU = 8
STATE = ("e_y", "e_psi", "v", "s", "dv", "a_act", "a_prev", "delta_prev")
CONTROL = (
    "a",
    "delta",
    "slack_lon",
    "slack_left",
    "slack_right",
    "corner",
    "path",
    "speed_excess",
)
SCALARS = ("friction", "observability", "speed_ref", "lead_flag", "follow_flag", "lane_width")
"""The scalar parameters after the curvature blocks, in order."""


@dataclass(frozen=True)
class ParameterLayout:
    """Where each parameter sits in the NLP's parameter vector."""

    horizon: int

    @property
    def size(self) -> int:
        """Length of the parameter vector."""
        return NX + 3 * self.horizon + len(SCALARS)

    @property
    def curvatures(self) -> slice:
        """Both curvature blocks (per stage, and the largest within each stopping distance)."""
        return slice(NX, NX + 2 * self.horizon)

    @property
    def speed_limits(self) -> slice:
        """The anticipation speed limits of x_1 .. x_N."""
        return slice(NX + 2 * self.horizon, NX + 3 * self.horizon)

    def scalar(self, name: str) -> int:
        """Index of one of :data:`SCALARS`."""
        return NX + 3 * self.horizon + SCALARS.index(name)

    def pack(
        self,
        x0: np.ndarray,
        curvature: np.ndarray,
        curvature_max: np.ndarray,
        speed_limits: np.ndarray,
        friction: float,
        observability: float,
        speed_ref: float,
        lead_flag: float,
        follow_flag: float,
        lane_width: float,
    ) -> np.ndarray:
        """The parameter vector for one solve."""
        return np.concatenate(
            [
                x0,
                curvature,
                curvature_max,
                speed_limits,
                [friction, observability, speed_ref, lead_flag, follow_flag, lane_width],
            ]
        )
