"""The shipped classifier in the loop: the camera feeds it, CASE-MPC drives on its answers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.context.config import ContextConfig
from vlm_case.episode.compose import run_episode
from vlm_case.scenarios.catalogue import paper_scenario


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
    scenario = paper_scenario(town, condition, speed_kph)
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


def test_the_camera_shows_a_surface_change_before_the_wheels_reach_it(renderer: object) -> None:
    """Dry, then snow from a point on the route: far before it the classifier reads dry,
    on the snow it reads snow (what it reads in between is the transition study's finding)."""
    from vlm_case.context.backends import ContextRequest
    from vlm_case.context.backends.classifier import FRAME_SIZE, ClassifierBackend
    from vlm_case.context.labels import RoadSurface
    from vlm_case.sim.camera.feed import CameraFeed
    from vlm_case.sim.route import load_route
    from vlm_case.sim.surfaces import SurfaceProfile

    del renderer  # only to skip where no OpenGL context can be made
    route = load_route("town04")
    change_s = route.route_start_s_m + 0.5 * route.length_m
    profile = SurfaceProfile((0.0, change_s), (RoadSurface.DRY, RoadSurface.SNOW))
    scenario = replace(paper_scenario("town04", "N1", 70.0), surfaces=profile)
    classifier = ClassifierBackend.load()
    readings = {}
    for seed in (11, 12):
        feed = CameraFeed(scenario, route, FRAME_SIZE, seed)
        for name, s_m in (("far before", change_s - 200.0), ("on it", change_s + 30.0)):
            image = feed.frame(s_m, 0.0, 0.0, None)
            # The truth rides along in every request; the classifier never looks at it.
            answer = classifier.infer(ContextRequest(seed, 0.0, image, scenario.context))
            assert answer.context is not None
            readings[(seed, name)] = answer.context.road_surface
        feed.close()
    assert {readings[(seed, "far before")] for seed in (11, 12)} == {RoadSurface.DRY}
    assert {readings[(seed, "on it")] for seed in (11, 12)} == {RoadSurface.SNOW}
