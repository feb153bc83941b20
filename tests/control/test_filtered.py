"""The safety filter wraps any controller through the controller interface."""

from __future__ import annotations

from dataclasses import replace

from vlm_case.control.filtered import SafetyFilteredController
from vlm_case.control.pure_pursuit.controller import PurePursuitController
from vlm_case.episode.compose import run_episode
from vlm_case.loop.outcome import Outcome
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.lead import LeadBrakeModel
from vlm_case.sim.route import load_route


def test_filter_turns_a_rear_end_into_a_safe_stop_for_plain_pure_pursuit() -> None:
    route = load_route("town04")
    # Wet, rainy night, and a stress test: the lead brakes at 6 m/s^2 although the wet road
    # allows 3.7 (the ideal lead model), which plain pure pursuit cannot follow.
    paper = paper_scenario("town04", "C2", 80.0)
    assert paper.lead is not None
    scenario = replace(paper, lead=replace(paper.lead, brake_model=LeadBrakeModel.IDEAL))
    plain = run_episode(scenario, PurePursuitController(route), route=route)
    filtered = run_episode(
        scenario, SafetyFilteredController(PurePursuitController(route)), route=route
    )
    assert plain.outcome is Outcome.COLLISION
    assert filtered.outcome is Outcome.SUCCESS
    assert filtered.log["gap_m"][-1] >= 3.0
    assert filtered.controller == "pure-pursuit+filter"
