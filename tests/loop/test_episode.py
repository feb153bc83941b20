"""The closed loop end to end: outcomes emerge from physics, runs are deterministic per seed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.control.base import ControlOutput, Observation
from vlm_case.control.pure_pursuit.controller import PurePursuitController
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.episode.compose import compose_loop, run_episode
from vlm_case.loop.config import LoopConfig
from vlm_case.loop.log_schema import LOG_COLUMNS
from vlm_case.loop.outcome import Outcome
from vlm_case.scenarios.catalogue import paper_catalogue, paper_scenario
from vlm_case.sim.config import RoadConfig
from vlm_case.sim.route import load_route
from vlm_case.validation import InvalidInputError

TOWN03 = load_route("town03")
TOWN04 = load_route("town04")


def _run(town: str, condition: str, speed: float, seed: int = 0):  # type: ignore[no-untyped-def]
    route = TOWN03 if town == "town03" else TOWN04
    return run_episode(
        paper_scenario(town, condition, speed), PurePursuitController(route), seed=seed, route=route
    )


def test_smoke_lead_braking_on_dry_stops_behind_the_lead() -> None:
    result = _run("town03", "C1", 60.0)
    assert result.outcome is Outcome.SUCCESS
    final_gap = result.log["gap_m"][-1]
    assert final_gap >= 3.0
    assert result.log["speed_mps"][-1] < 0.05
    assert result.log["lead_speed_mps"][-1] == 0.0
    assert set(result.log) == set(LOG_COLUMNS)
    assert len({len(column) for column in result.log.values()}) == 1
    summary = result.summary()
    assert summary["outcome"] == "success"
    assert summary["scenario_id"] == "town03-C1-60"


def test_dry_route_is_completed_at_90_kph() -> None:
    result = _run("town04", "N1", 90.0)
    assert result.outcome is Outcome.SUCCESS
    assert result.log["s_m"][-1] >= TOWN04.route_end_s_m
    assert result.metrics.distance_m > 1100.0  # run-up included
    assert result.metrics.min_clearance_m > 0.0


def test_snow_at_90_kph_slides_out_of_the_first_curve() -> None:
    # The 195.5 m arc holds about 65 km/h at f_m mu g on snow: physics, not a rule, decides.
    result = _run("town04", "N3", 90.0)
    assert result.outcome is Outcome.LANE_DEPARTURE
    assert result.metrics.min_footprint_clearance_m < 0.0
    route_s = result.log["s_m"][-1] - TOWN04.route_start_s_m
    assert 62.0 < route_s < 371.0  # on the first arc
    assert result.metrics.max_friction_usage > 1.0
    assert result.metrics.max_grip_usage == pytest.approx(0.85 * result.metrics.max_friction_usage)


def test_a_failed_run_is_driven_on_to_where_the_paper_ends_it() -> None:
    result = _run("town04", "N3", 90.0)
    log = result.log
    overrun = log["after_outcome"]
    first = int(np.argmax(overrun))
    # The outcome came with the footprint's first crossing, when the reference point was
    # still inside the lane (clearance >= -w_v / 2); the overrun went on until it was out.
    assert log["footprint_clearance_m"][first - 1] < 0.0
    assert abs(log["lateral_offset_m"][first - 1]) < 1.75
    assert overrun[first:].all()
    assert result.paper_outcome is Outcome.LANE_DEPARTURE
    assert abs(log["lateral_offset_m"][-1]) >= 1.75
    assert result.metrics.min_clearance_m <= -0.95 + 1e-9  # the paper's negative clearance
    assert result.summary()["paper_outcome"] == "lane_departure"
    without = run_episode(
        paper_scenario("town04", "N3", 90.0),
        PurePursuitController(TOWN04),
        route=TOWN04,
        config=VlmCaseConfig(loop=LoopConfig(failure_overrun_s=0.0)),
    )
    assert not without.log["after_outcome"].any()
    assert without.metrics.min_clearance_m > result.metrics.min_clearance_m


def test_runs_are_deterministic_per_seed() -> None:
    first = _run("town03", "L2", 40.0, seed=5)
    again = _run("town03", "L2", 40.0, seed=5)
    other = _run("town03", "L2", 40.0, seed=6)
    for name in LOG_COLUMNS:
        if name != "solve_time_s":  # wall time, the one thing that may differ
            np.testing.assert_array_equal(first.log[name], again.log[name])
    assert not np.array_equal(first.log["lateral_offset_m"], other.log["lateral_offset_m"])


class _BadController:
    name = "bad"

    def __init__(self, accel: float, steer: float, after_steps: int) -> None:
        self._action = (accel, steer)
        self._after = after_steps
        self._steps = 0

    def reset(self) -> None:
        self._steps = 0

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        del observation, theta
        self._steps += 1
        if self._steps > self._after:
            return ControlOutput(*self._action)
        return ControlOutput(1.0, 0.0)


@pytest.mark.parametrize(
    ("accel", "steer", "message"),
    [
        (math.nan, 0.0, "not finite"),
        (0.0, math.inf, "not finite"),
        (25.0, 0.0, "accel_mps2 25.000 outside"),
        (0.0, 1.2, "steer_rad 1.200 outside"),
    ],
)
def test_bad_actions_end_the_run_as_a_controller_fault(
    accel: float, steer: float, message: str
) -> None:
    scenario = paper_scenario("town04", "N1", 70.0)
    loop = compose_loop(VlmCaseConfig(), scenario, route=TOWN04)
    controller = _BadController(accel, steer, after_steps=10)
    while True:
        observation, theta = loop.observe()
        before = loop.world.plant.state_vector
        outcome = loop.apply(controller.act(observation, theta))
        if outcome is not None:
            break
    assert outcome is Outcome.CONTROLLER_FAULT
    assert message in loop.reason
    np.testing.assert_array_equal(loop.world.plant.state_vector, before)  # never integrated
    result = loop.result()
    assert math.isnan(result.log["accel_cmd_mps2"][-1])
    assert len(result.log["time_s"]) == 11


def test_a_finished_run_cannot_be_stepped() -> None:
    loop = compose_loop(VlmCaseConfig(), paper_scenario("town03", "N1", 40.0), route=TOWN03)
    with pytest.raises(RuntimeError, match="not ended"):
        loop.result()
    loop.observe()
    loop.apply(ControlOutput(math.nan, 0.0))
    with pytest.raises(RuntimeError, match="has ended"):
        loop.apply(ControlOutput(0.0, 0.0))


def test_a_car_that_never_drives_times_out() -> None:
    scenario = paper_scenario("town03", "C1", 40.0)
    loop = compose_loop(VlmCaseConfig(), scenario, route=TOWN03)
    while True:
        loop.observe()
        if loop.apply(ControlOutput(0.0, 0.0)) is not None:
            break
    assert loop.outcome is Outcome.TIMEOUT  # not a "success" behind the stopped lead


@pytest.mark.parametrize(
    ("town", "condition", "speed", "message"),
    [
        ("town10", "N1", 50.0, "unknown town 'town10'"),
        ("town03", "Z9", 50.0, "unknown condition 'Z9'"),
        ("town03", "N1", -5.0, "speed_kph: must be > 0"),
        ("town03", "N1", math.nan, "speed_kph"),
    ],
)
def test_bad_scenarios_are_rejected(town: str, condition: str, speed: float, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        paper_scenario(town, condition, speed)


def test_the_paper_catalogue_has_66_scenarios() -> None:
    scenarios = [spec.build(RoadConfig())[0] for spec in paper_catalogue()]
    assert len(scenarios) == 66
    assert len({s.scenario_id for s in scenarios}) == 66
    by_group: dict[str, int] = {}
    for scenario in scenarios:
        by_group[scenario.group] = by_group.get(scenario.group, 0) + 1
    assert sorted(by_group.values()) == [18, 18, 30]
    c3 = next(s for s in scenarios if s.scenario_id == "town04-C3-90")
    assert c3.friction.at(500.0) == 0.2
    assert c3.target_speed_mps == pytest.approx(25.0)
