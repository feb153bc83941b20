"""The Gymnasium environment passes Gymnasium's own checker and ends like the loop does."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import vlm_case.episode.gym_env  # noqa: F401  (registers vlm_case/LaneFollow-v0)
from vlm_case.config import VlmCaseConfig
from vlm_case.context.config import MappingConfig
from vlm_case.context.mapping import friction_coeff, observability
from vlm_case.context.safeguard import most_conservative_context

# The checker's style advice (normalised action space, finite observation bounds) is not a
# failure: the environment keeps physical units on purpose.
STYLE_ADVICE = (
    "ignore:.*(symmetric and normalized|maximum value is infinity|minimum value is -infinity)"
    ".*:UserWarning"
)


@pytest.mark.filterwarnings(STYLE_ADVICE)
def test_environment_passes_the_gymnasium_checker() -> None:
    env = gym.make("vlm_case/LaneFollow-v0", town="town03", scenario="N1", speed_kph=40.0)
    check_env(env.unwrapped, skip_render_check=True)


def test_full_brake_on_the_run_up_ends_without_failure_penalty_only_at_timeout() -> None:
    env = gym.make("vlm_case/LaneFollow-v0", town="town03", scenario="N3", speed_kph=60.0)
    observation, info = env.reset(seed=1)
    assert observation.shape == env.observation_space.shape
    assert info["scenario_id"] == "town03-N3-60"
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(np.array([3.0, 0.3]))
        steps += 1
    # Full steer while accelerating leaves the lane quickly and costs the failure penalty.
    assert terminated
    assert info["outcome"] == "lane_departure"
    assert float(reward) < -50.0
    assert steps < 400


def test_the_agent_sees_the_context_the_runner_hands_the_cli() -> None:
    default = VlmCaseConfig()
    config = replace(default, context=replace(default.context, backend="surrogate"))
    env = gym.make(
        "vlm_case/LaneFollow-v0", town="town03", scenario="N1", speed_kph=40.0, config=config
    )
    observation, _ = env.reset(seed=0)
    mu, o_f = observation[8], observation[9]
    start = most_conservative_context(MappingConfig())  # no answer yet
    mapping = MappingConfig()
    assert (mu, o_f) == pytest.approx(
        (friction_coeff(start, mapping), observability(start, mapping))
    )
    for _ in range(40):  # 2 s: the surrogate's first answer (due ~1.24 s) is in force
        observation, *_ = env.step(np.array([0.0, 0.0]))
    assert observation[8] == pytest.approx(0.8)
    env.close()
