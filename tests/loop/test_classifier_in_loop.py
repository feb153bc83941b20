"""The shipped classifier in the loop: the camera feeds it, CASE-MPC drives on its answers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.context.settings import ContextConfig
from vlm_case.loop.compose import run_episode
from vlm_case.sim.scenario import make_scenario


@pytest.mark.parametrize(
    ("town", "condition", "speed_kph"), [("town03", "C3", 60.0), ("town04", "N3", 90.0)]
)
def test_case_mpc_completes_the_route_reading_the_camera(
    town: str, condition: str, speed_kph: float
) -> None:
    default = VlmCaseConfig()
    config = replace(
        default,
        context=ContextConfig(backend="classifier"),
        controller=replace(default.controller, name="case-mpc"),
    )
    scenario = make_scenario(town, condition, speed_kph)
    result = run_episode(scenario, config=config, seed=0)
    assert result.outcome.value == "success", result.summary()
    log = result.log
    accepted = [event for event in log["context_event"] if " accepted: " in event]
    rejected = [event for event in log["context_event"] if " rejected: " in event]
    assert len(accepted) >= 5
    assert not rejected
    # Every frame was read from the camera: the context in force is the truth once current,
    # up to a wrong answer the safeguard held back (it never relaxes on one answer).
    current = log["context_status"] == "current"
    assert np.mean(current) > 0.8
    truth = "/".join(scenario.context.to_json_dict().values())
    assert np.mean(log["context_in_force"][current] == truth) > 0.9
    assert np.all(log["mu_context"][current] <= log["mu_true"][current] + 1e-9)
