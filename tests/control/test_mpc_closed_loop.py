"""Closed-loop behaviour of the MPC family (issue checks; about a minute on one core).

On Town04 at 90 km/h on snow the CASE-MPC slows before the 195.5 m arc and completes the
route; Base and Fixed-Envelope MPC do not slow and slide out. Following a constant-speed lead
the CASE-MPC's gap opens as o_f falls. Behind a lead that brakes on snow it stops with at
least d_stop, in lane. Its commands stay inside U_safe wherever it reported no slack.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.context.config import ContextConfig
from vlm_case.control.config import ControllerConfig
from vlm_case.control.mpc.variants import make_mpc
from vlm_case.envelope import Action, EnvelopeConfig, LaneState, evaluate_envelope
from vlm_case.episode.compose import run_episode
from vlm_case.episode.result import EpisodeResult
from vlm_case.loop.config import LoopConfig
from vlm_case.loop.outcome import Outcome
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.route import load_route

TOWN04 = load_route("town04")
FIRST_ARC_M = (63.7, 370.6)
NOISELESS = LoopConfig(
    gap_noise_m=0.0, offset_noise_m=0.0, heading_noise_rad=0.0, speed_noise_mps=0.0
)


# The controllers on the simulator's truth: perception is tested elsewhere.
ORACLE = ContextConfig(backend="oracle")


def _run(
    controller: str, condition: str, speed_kph: float, loop: LoopConfig | None = None
) -> EpisodeResult:
    scenario = paper_scenario("town04", condition, speed_kph)
    config = VlmCaseConfig(
        loop=loop if loop is not None else LoopConfig(),
        controller=ControllerConfig(name=controller),
        context=ORACLE,
    )
    return run_episode(scenario, config=config, route=TOWN04)


def _speeds_on_first_arc_kph(result: EpisodeResult) -> np.ndarray:
    s = result.log["s_m"] - TOWN04.route_start_s_m
    on_arc = (s >= FIRST_ARC_M[0]) & (s <= FIRST_ARC_M[1])
    return 3.6 * result.log["speed_mps"][on_arc]


@pytest.fixture(scope="module")
def snow_case() -> EpisodeResult:
    return _run("case-mpc", "N3", 90.0)


def test_case_mpc_slows_before_the_snowy_curve_and_completes_the_route(
    snow_case: EpisodeResult,
) -> None:
    assert snow_case.outcome is Outcome.SUCCESS
    assert snow_case.metrics.min_footprint_clearance_m > 0.0
    on_arc = _speeds_on_first_arc_kph(snow_case)
    # sqrt(f_m mu g R) on the 195.5 m arc is 65 km/h; the cornering penalty keeps it below.
    assert on_arc.max() < 66.0
    assert 3.6 * snow_case.log["speed_mps"].max() > 80.0  # it does reach speed elsewhere


@pytest.mark.parametrize("controller", ["base-mpc", "fixed-envelope-mpc"])
def test_non_adaptive_mpcs_do_not_slow_and_slide_out(controller: str) -> None:
    result = _run(controller, "N3", 90.0)
    assert result.outcome is Outcome.LANE_DEPARTURE
    assert _speeds_on_first_arc_kph(result).min() > 80.0


def test_following_gap_grows_as_observability_falls() -> None:
    gaps = {}
    for condition in ("L1", "L3", "L2", "L4", "L5"):
        result = _run("case-mpc", condition, 90.0)
        assert result.outcome is Outcome.SUCCESS
        gaps[condition] = result.metrics.mean_gap_converged_m
    ordered = [gaps[c] for c in ("L1", "L3", "L2", "L4", "L5")]
    assert ordered == sorted(ordered), gaps
    assert ordered[-1] > ordered[0] + 10.0


@pytest.fixture(scope="module")
def snow_braking() -> EpisodeResult:
    return _run("case-mpc", "C3", 90.0, NOISELESS)


def test_lead_braking_on_snow_stops_behind_the_lead_in_lane(snow_braking: EpisodeResult) -> None:
    assert snow_braking.outcome is Outcome.SUCCESS
    assert snow_braking.log["gap_m"][-1] >= EnvelopeConfig().standstill_gap_m
    assert snow_braking.log["speed_mps"][-1] < 0.05
    assert snow_braking.metrics.min_footprint_clearance_m > 0.0
    # It planned with the oracle's snow context throughout.
    assert np.all(snow_braking.log["mu_used"] == 0.2)
    assert np.allclose(snow_braking.log["o_f_used"], 5 / 6)


def test_commands_stay_inside_the_envelope_unless_slack_was_reported(
    snow_braking: EpisodeResult,
) -> None:
    controller = make_mpc("case-mpc")
    # The solver's rows: its braking floor, no smoothing (smoothing only adds margin).
    envelope = dataclasses.replace(
        controller.config.envelope_for_mpc(EnvelopeConfig()), smoothing=EnvelopeConfig().smoothing
    )
    log = snow_braking.log
    clean = (log["fallback"] == 0.0) & np.isfinite(log["accel_cmd_mps2"])
    slack_free = clean & (log["slack_used"] < 1e-6)
    assert clean.mean() > 0.9
    assert slack_free.sum() > 100
    theta = (log["mu_used"], np.minimum(log["o_f_used"], 1.0))
    curvature = np.abs(TOWN04.curvature_at(log["s_m"]))
    state = LaneState(
        lateral_offset_m=log["lateral_offset_m"],
        heading_error_rad=log["heading_error_rad"],
        speed_mps=log["speed_mps"],
        gap_m=log["gap_m"],
        lead_speed_mps=log["lead_speed_mps"],
        lane_width_m=log["lane_width_m"],
        curvature_ahead_1pm=curvature,
    )
    commanded = np.nan_to_num(log["accel_cmd_mps2"]), np.nan_to_num(log["steer_cmd_rad"])
    friction = evaluate_envelope(state, Action(*commanded), theta, envelope)
    # The friction circle is hard: every applied solution respects it (solver tolerance).
    assert np.all(friction.friction_margin_mps2[clean] > -1e-3)
    # The lateral rule is evaluated with the acceleration actually acting (the lag state).
    acting = Action(log["accel_applied_mps2"], commanded[1])
    lateral = evaluate_envelope(state, acting, theta, envelope)
    lateral_margin = np.minimum(lateral.lat_margin_left_m, lateral.lat_margin_right_m)
    assert np.all(lateral_margin[slack_free] > -1e-3)
    assert np.all(lateral.lon_margin_m[slack_free] > -1e-2)


def test_rti_mode_drives_the_snowy_town03_route_in_lane() -> None:
    from vlm_case.control.mpc.config import MpcConfig, SolverKind

    route = load_route("town03")
    config = VlmCaseConfig(
        controller=ControllerConfig(name="case-mpc", mpc=MpcConfig(solver=SolverKind.RTI))
    )
    result = run_episode(paper_scenario("town03", "N3", 60.0), config=config, route=route)
    assert result.outcome is Outcome.SUCCESS
    assert result.metrics.min_footprint_clearance_m > 0.0
    assert np.all(result.log["iterations"][result.log["fallback"] == 0] == 1)  # one SQP step


def test_the_log_shows_the_theta_each_variant_planned_with() -> None:
    # Wet road (mu 0.4), heavy rain at night (o_f 0.5): Fixed-Envelope plans with its frozen
    # 0.8 / 1, the friction-only ablation with the context's mu and o_f = 1; the context
    # column shows what the context said.
    expected = {
        "fixed-envelope-mpc": (0.8, 1.0),
        "friction-only-mpc": (0.4, 1.0),
        "visibility-only-mpc": (0.8, 0.5),
        "case-mpc": (0.4, 0.5),
    }
    for controller, (mu, o_f) in expected.items():
        config = VlmCaseConfig(
            loop=LoopConfig(timeout_factor=0.1),
            controller=ControllerConfig(name=controller),
            context=ORACLE,
        )
        log = run_episode(paper_scenario("town03", "C2", 40.0), config=config).log
        assert np.all(log["mu_used"] == mu), controller
        assert np.allclose(log["o_f_used"], o_f), controller
        assert np.all(log["mu_context"] == 0.4)
        assert np.allclose(log["o_f_context"], 0.5)
