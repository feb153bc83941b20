"""The context pipeline in the closed loop: backends, the truth under the car, the log."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.context.config import (
    ContextConfig,
    FrictionTableConfig,
    MappingConfig,
    SafeguardConfig,
)
from vlm_case.context.in_force import ContextInForce, ContextStatus
from vlm_case.context.labels import RoadSurface
from vlm_case.control.base import ControlOutput, Observation
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.episode.compose import compose_loop, compose_run, run_episode
from vlm_case.loop.config import LoopConfig
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.camera import feed as camera_feed
from vlm_case.sim.camera.renderer import RendererUnavailableError
from vlm_case.sim.route import load_route
from vlm_case.sim.surfaces import SurfaceProfile

TOWN03 = load_route("town03")
SHORT = LoopConfig(timeout_factor=0.3)  # a quarter of the route is enough here


def _config(**context: object) -> VlmCaseConfig:
    settings: dict[str, object] = {"backend": "oracle", **context}
    return VlmCaseConfig(loop=SHORT, context=ContextConfig(**settings))  # type: ignore[arg-type]


def test_runs_with_the_surrogate_are_the_same_for_a_seed() -> None:
    scenario = paper_scenario("town03", "C2", 40.0)
    config = _config(
        backend="surrogate",
        surrogate=replace(
            ContextConfig().surrogate, road_surface_accuracy=0.7, illumination_accuracy=0.7
        ),
    )
    first = run_episode(scenario, config=config, seed=4, route=TOWN03).log
    again = run_episode(scenario, config=config, seed=4, route=TOWN03).log
    other = run_episode(scenario, config=config, seed=5, route=TOWN03).log
    for name, values in first.items():
        if name == "solve_time_s":
            continue  # wall time, the one thing that may differ
        if values.dtype == object:
            assert list(values) == list(again[name]), name
        else:
            np.testing.assert_array_equal(values, again[name], err_msg=name)
    assert list(first["context_event"]) != list(other["context_event"])
    answers = [event for event in first["context_event"] if "accepted" in event]
    assert len(answers) >= 5
    assert any("held" in event for event in answers)  # a wrong dry answer was held back
    # The surrogate's latency is charged: the first answer is due about 1.24 s in.
    current = np.flatnonzero(first["context_status"] == "current")
    assert 0.9 < first["time_s"][current[0]] < 1.6


def test_the_oracle_answers_the_surface_under_the_car() -> None:
    base = paper_scenario("town03", "N1", 40.0)  # dry, clear day
    turn = TOWN03.route_start_s_m + 40.0
    scenario = replace(
        base, surfaces=SurfaceProfile((0.0, turn), (RoadSurface.DRY, RoadSurface.SNOW))
    )
    log = run_episode(scenario, config=_config(period_s=0.5), route=TOWN03).log
    on_snow = log["s_m"] >= turn + 10.0  # a period after the wheels reach it, at ~11 m/s
    assert np.all(log["mu_true"][on_snow] == 0.2)
    assert np.all(log["mu_context"][on_snow] == 0.2)
    dry = (log["s_m"] < turn) & (log["context_status"] == "current")
    assert np.all(log["mu_context"][dry] == 0.8)


def test_the_physics_is_not_the_perception() -> None:
    # A mis-calibrated Phi (snow read as mu 0.3) changes what the controller assumes, never
    # the road: the true friction stays the world's 0.2.
    mapping = MappingConfig(friction=FrictionTableConfig(snow=0.3))
    config = replace(_config(), mapping=mapping)
    scenario = paper_scenario("town03", "N3", 40.0, config.road)
    log = run_episode(scenario, config=config, route=TOWN03).log
    assert np.all(log["mu_true"] == 0.2)
    current = log["context_status"] == "current"
    assert np.all(log["mu_context"][current] == 0.3)


def test_a_backend_that_needs_no_image_gets_no_camera() -> None:
    loop = compose_loop(_config(), paper_scenario("town03", "N1", 40.0), route=TOWN03)
    assert loop.perception.camera is None
    loop.close()


def test_the_log_says_what_the_context_did() -> None:
    guard = SafeguardConfig(enabled=False)
    config = _config(backend="surrogate", safeguard=guard)
    log = run_episode(paper_scenario("town03", "C3", 40.0), config=config, route=TOWN03).log
    assert log["context_status"][0] == "waiting"
    assert log["context_in_force"][0] == "snow/heavy_rain/night/none"  # the conservative one
    assert np.isinf(log["context_age_s"][0])
    events = [event for event in log["context_event"] if event]
    assert events[0].startswith("frame 0 accepted: ")
    assert "applied" in events[0]


@pytest.mark.parametrize("backend", ["oracle", "surrogate"])
def test_every_backend_hands_the_same_context_to_vlm_mpc_through_the_observation(
    backend: str,
) -> None:
    config = replace(
        _config(backend=backend), controller=replace(VlmCaseConfig().controller, name="vlm-mpc")
    )
    result = run_episode(paper_scenario("town03", "L2", 40.0), config=config, route=TOWN03)
    assert result.outcome is not None
    assert result.summary()["context_backend"] == backend


def test_a_camera_backend_where_nothing_renders_fails_before_the_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def no_egl(width_px: int, height_px: int) -> None:
        raise RendererUnavailableError(f"no EGL display for {width_px}x{height_px}")

    monkeypatch.setattr(camera_feed, "Renderer", no_egl)
    scenario = paper_scenario("town03", "N1", 40.0)
    with pytest.raises(RendererUnavailableError, match="--context oracle"):
        compose_loop(_config(backend="classifier"), scenario, route=TOWN03)


class _StopAfter:
    """Holds the brake for ``steps`` control steps, then ends the run by raising."""

    name = "stop-after"

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self.seen: list[ContextInForce] = []

    def reset(self) -> None:
        self.seen.clear()

    def act(self, observation: Observation, theta: EnvelopeParameters) -> ControlOutput:
        del theta
        self.seen.append(observation.context)
        if len(self.seen) > self.steps:
            raise _StopError
        return ControlOutput(accel_mps2=-1.0, steer_rad=0.0)


class _StopError(Exception):
    pass


def test_in_real_time_the_loop_is_paced_and_the_context_arrives_on_the_wall_clock() -> None:
    config = _config(backend="surrogate", realtime=True)
    controller = _StopAfter(steps=40)  # 2 s of control periods
    scenario = paper_scenario("town03", "N1", 40.0)
    run = compose_run(config, scenario, route=TOWN03, controller=controller)
    start = time.monotonic()
    with pytest.raises(_StopError):
        run.drive()
    assert time.monotonic() - start >= 40 * 0.05 * 0.95  # never faster than the vehicle's clock
    # The surrogate stands for a VLM that answers after about 1.24 s: so it does on the wall
    # clock too, and the steps before its answer run on the conservative start.
    statuses = [state.status for state in controller.seen]
    first = statuses.index(ContextStatus.CURRENT)
    assert 0.9 / 0.05 <= first <= 1.7 / 0.05 + 2
    assert set(statuses[:first]) == {ContextStatus.WAITING}
    assert statuses[-1] is ContextStatus.CURRENT
    assert (
        run.loop.perception.runner._pool._shutdown
    )  # drive() released the worker even on an error
