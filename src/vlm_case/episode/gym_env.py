"""A Gymnasium environment around the closed loop, registered as ``vlm_case/LaneFollow-v0``.

    import vlm_case.episode.gym_env  # registers the environment
    env = gymnasium.make("vlm_case/LaneFollow-v0", town="town04", scenario="C3", speed_kph=90)


The agent plays the controller: each step it sends ``[accel_mps2, steer_rad]`` for one
control period (50 ms) and receives the lane-frame observation as a float32 vector:

    [e_y, e_psi, v, a_actual, delta_actual, gap (capped), v_lead - v, lead_valid,
     mu, o_f, target speed, curvature preview at 0, 5, ..., 300 m]

The reward is progress along the route in units of the target speed, minus a small lane-
keeping penalty; a run that ends in any failure outcome costs 100. ``mu`` and ``o_f`` are
those of the context in force, from the configured context backend through the same runner
and safeguard as ``vlm-case run``. ``info`` carries the outcome and, at the end, the run's
metrics. Requires the ``gym`` extra (gymnasium).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vlm_case.config import VlmCaseConfig
from vlm_case.control.base import ControlOutput
from vlm_case.episode.compose import compose_loop
from vlm_case.loop.closed_loop import ClosedLoop
from vlm_case.loop.outcome import Outcome
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.route import Route, load_route

ENV_ID = "vlm_case/LaneFollow-v0"
GAP_CAP_M = 200.0
FAILURE_PENALTY = 100.0


class LaneFollowEnv(gym.Env[np.ndarray, np.ndarray]):
    """Lane keeping and car following on the CARLA routes (see module docstring).

    Args:
        town: ``"town03"`` or ``"town04"``.
        scenario: condition id (N1-N3, L1-L5, C1-C3).
        speed_kph: ego target (N) or lead speed (L, C).
        config: the resolved configuration (its controller section is unused: the agent
            drives).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012  (Gymnasium's API)

    def __init__(
        self,
        town: str = "town04",
        scenario: str = "N1",
        speed_kph: float = 70.0,
        config: VlmCaseConfig | None = None,
    ) -> None:
        self._config = config if config is not None else VlmCaseConfig()
        self._scenario = paper_scenario(town, scenario, speed_kph, self._config.road)
        self._route: Route = load_route(self._scenario.town)
        vehicle = self._config.vehicle
        self.action_space = spaces.Box(
            low=np.array([-vehicle.brake_max_mps2, -vehicle.steer_max_rad], dtype=np.float32),
            high=np.array([vehicle.accel_max_mps2, vehicle.steer_max_rad], dtype=np.float32),
            dtype=np.float32,
        )
        settings = self._config.loop
        preview = round(settings.preview_horizon_m / settings.preview_step_m) + 1
        self.observation_space = spaces.Box(
            low=-np.inf, high=np.inf, shape=(11 + preview,), dtype=np.float32
        )
        self._loop: ClosedLoop | None = None
        self._last_s_m = 0.0

    def _vector(self) -> np.ndarray:
        assert self._loop is not None
        observation, theta = self._loop.observe()
        gap = min(observation.gap_m, GAP_CAP_M) if observation.lead_valid else GAP_CAP_M
        head = [
            observation.lateral_offset_m,
            observation.heading_error_rad,
            observation.speed_mps,
            observation.accel_mps2,
            observation.steer_rad,
            gap,
            observation.lead_speed_mps - observation.speed_mps if observation.lead_valid else 0.0,
            float(observation.lead_valid),
            theta.friction_coeff,
            theta.observability,
            observation.target_speed_mps,
        ]
        return np.concatenate([head, observation.preview_curvature_1pm]).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new run (the seed fixes jitter and sensor noise)."""
        super().reset(seed=seed)
        del options
        run_seed = int(self.np_random.integers(0, 2**31 - 1))
        self.close()
        self._loop = compose_loop(self._config, self._scenario, seed=run_seed, route=self._route)
        self._last_s_m = self._loop.s_m
        return self._vector(), {"scenario_id": self._scenario.scenario_id, "run_seed": run_seed}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one action for one control period."""
        if self._loop is None:
            raise RuntimeError("call reset() before step()")
        accel, steer = (float(value) for value in np.asarray(action, dtype=np.float64).ravel())
        outcome = self._loop.apply(ControlOutput(accel_mps2=accel, steer_rad=steer))
        loop = self._loop
        progress = (loop.s_m - self._last_s_m) / (
            self._scenario.target_speed_mps * self._config.loop.control_period_s
        )
        self._last_s_m = loop.s_m
        info: dict[str, Any] = {"outcome": None if outcome is None else str(outcome)}
        if outcome is None:
            observation = self._vector()
            reward = progress - 0.1 * float(observation[0]) ** 2
            return observation, reward, False, False, info
        result = loop.result()
        info["metrics"] = result.metrics.to_json()
        info["reason"] = result.reason
        reward = progress
        if outcome not in (Outcome.SUCCESS, Outcome.TIMEOUT):
            reward -= FAILURE_PENALTY
        return (
            self._vector(),
            reward,
            outcome is not Outcome.TIMEOUT,
            outcome is Outcome.TIMEOUT,
            info,
        )

    def close(self) -> None:
        """Release the current run (its context worker and camera)."""
        if self._loop is not None:
            self._loop.close()
            self._loop = None


def register_envs() -> None:
    """Register the environment with Gymnasium (idempotent; runs on import)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="vlm_case.episode.gym_env:LaneFollowEnv")


register_envs()
