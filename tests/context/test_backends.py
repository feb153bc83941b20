"""The backends behind the one protocol: registry, oracle, surrogate, the shipped model."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from vlm_case.context.backends import BackendError, ContextRequest
from vlm_case.context.backends.classifier import FRAME_SIZE, shipped_weights_path
from vlm_case.context.backends.config import SurrogateConfig, SurrogateErrorMode
from vlm_case.context.backends.registry import make_backend
from vlm_case.context.config import ContextConfig
from vlm_case.context.labels import FIELD_TYPES, RoadSurface, SceneContext
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.scenarios.paper import CONDITIONS, get_condition
from vlm_case.sim.camera.feed import CameraFeed
from vlm_case.sim.camera.renderer import Renderer
from vlm_case.sim.route import load_route
from vlm_case.validation import ConfigError

TRUTH = get_condition("C2").context  # wet, heavy rain, night, partial light


def _request(frame_id: int, image: object = None) -> ContextRequest:
    return ContextRequest(frame_id, 0.0, image, TRUTH)  # type: ignore[arg-type]


def test_an_unknown_backend_is_refused_with_the_known_names() -> None:
    with pytest.raises(ConfigError, match="known: classifier, openai, oracle, surrogate"):
        ContextConfig(backend="gpt")
    config = ContextConfig()
    object.__setattr__(config, "backend", "gpt")  # past the config's own check
    with pytest.raises(BackendError, match="unknown context backend 'gpt'"):
        make_backend(config)


def test_the_oracle_answers_the_truth_with_full_confidence() -> None:
    oracle = make_backend(ContextConfig(backend="oracle"))
    assert oracle.image_size is None
    answer = oracle.infer(_request(3))
    assert (answer.frame_id, answer.context) == (3, TRUTH)
    assert answer.confidence == dict.fromkeys(FIELD_TYPES, 1.0)


def test_the_surrogate_is_wrong_as_often_as_configured_and_picks_the_other_labels() -> None:
    settings = replace(SurrogateConfig(), road_surface_accuracy=0.7, weather_accuracy=1.0)
    surrogate = make_backend(ContextConfig(backend="surrogate", surrogate=settings), seed=9)
    answers = [surrogate.infer(_request(i)).context for i in range(4000)]
    surfaces = Counter(answer.road_surface for answer in answers if answer is not None)
    wrong = 4000 - surfaces[RoadSurface.WET]
    assert abs(wrong / 4000 - 0.3) < 0.03  # 4 standard deviations
    # A wrong answer is one of the other labels, each about as often.
    assert abs(surfaces[RoadSurface.DRY] - surfaces[RoadSurface.SNOW]) < 0.15 * wrong
    assert all(answer is not None and answer.weather == TRUTH.weather for answer in answers)


@pytest.mark.parametrize(
    ("mode", "field", "truth", "read"),
    [
        ("snow_as_dry", "road_surface", "snow", "dry"),
        ("snow_as_dry", "road_surface", "wet", "dry"),
        ("fog_as_clear", "weather", "dense_fog", "clear"),
        ("fog_as_clear", "weather", "heavy_rain", "clear"),
    ],
)
def test_a_directed_error_mode_reads_the_dangerous_label(
    mode: str, field: str, truth: str, read: str
) -> None:
    settings = replace(
        SurrogateConfig(),
        road_surface_accuracy=0.6,
        weather_accuracy=0.6,
        error_mode=SurrogateErrorMode(mode),
    )
    surrogate = make_backend(ContextConfig(backend="surrogate", surrogate=settings), seed=4)
    context = SceneContext.from_labels(**{**TRUTH.to_json_dict(), field: truth})
    answers = [surrogate.infer(ContextRequest(i, 0.0, None, context)).context for i in range(2000)]
    readings = Counter(str(getattr(answer, field)) for answer in answers if answer is not None)
    assert set(readings) == {truth, read}
    assert abs(readings[read] / 2000 - 0.4) < 0.045  # 4 standard deviations
    other = "weather" if field == "road_surface" else "road_surface"
    # The other field's errors stay uniform over its other labels.
    assert len({str(getattr(a, other)) for a in answers if a is not None}) == 3


def test_a_dry_road_misread_under_snow_as_dry_is_read_as_wet_or_snow() -> None:
    settings = replace(
        SurrogateConfig(), road_surface_accuracy=0.5, error_mode=SurrogateErrorMode.SNOW_AS_DRY
    )
    surrogate = make_backend(ContextConfig(backend="surrogate", surrogate=settings), seed=4)
    dry = replace(TRUTH, road_surface=RoadSurface.DRY)
    readings = Counter(
        surrogate.infer(ContextRequest(i, 0.0, None, dry)).context.road_surface  # type: ignore[union-attr]
        for i in range(400)
    )
    assert set(readings) == {RoadSurface.DRY, RoadSurface.WET, RoadSurface.SNOW}


def test_the_surrogate_draws_depend_on_seed_and_frame_only() -> None:
    settings = replace(SurrogateConfig(), road_surface_accuracy=0.5, illumination_accuracy=0.5)
    config = ContextConfig(backend="surrogate", surrogate=settings)
    first, again, other = (make_backend(config, seed) for seed in (1, 1, 2))
    ids = list(range(50))
    forward = [first.infer(_request(i)).context for i in ids]
    backward = [again.infer(_request(i)).context for i in reversed(ids)][::-1]
    assert forward == backward
    assert forward != [other.infer(_request(i)).context for i in ids]


def test_the_surrogate_latency_follows_the_papers_measurement() -> None:
    surrogate = make_backend(ContextConfig(backend="surrogate"))
    rng = np.random.default_rng(0)
    latencies = np.array([surrogate.simulated_latency_s(rng) for _ in range(5000)])
    assert latencies.mean() == pytest.approx(1.24, abs=0.01)
    assert latencies.std() == pytest.approx(0.1, abs=0.01)
    floored = make_backend(
        ContextConfig(backend="surrogate", surrogate=replace(SurrogateConfig(), latency_mean_s=0.0))
    )
    assert min(floored.simulated_latency_s(rng) for _ in range(100)) == 0.2


def test_the_shipped_model_fits_in_the_package_and_loads() -> None:
    path = shipped_weights_path()
    assert path.stat().st_size <= 5 * 1024 * 1024
    classifier = make_backend(ContextConfig())  # the default backend
    assert classifier.name == "classifier"
    assert classifier.image_size == FRAME_SIZE


def test_the_shipped_model_reads_the_papers_conditions_on_unseen_looks(
    renderer: Renderer,  # skips (or fails in CI) where nothing can render
) -> None:
    del renderer
    classifier = make_backend(ContextConfig())
    wrong, frames = [], 0
    for town in ("town03", "town04"):
        route = load_route(town)
        for condition in CONDITIONS:
            scenario = paper_scenario(town, condition, 40.0 if town == "town03" else 70.0)
            for seed in (1001, 1002):  # seeds no dataset here was rendered with
                feed = CameraFeed(scenario, route, FRAME_SIZE, seed)
                s_m = route.route_start_s_m + 0.85 * route.length_m
                image = feed.frame(s_m, 0.1, 0.0, s_m + 30.0)
                feed.close()
                answer = classifier.infer(ContextRequest(frames, 0.0, image, scenario.context))
                frames += 1
                if answer.context != scenario.context:
                    wrong.append((town, condition, seed, answer.raw))
    assert frames == 44
    assert len(wrong) <= 2, wrong  # 95 % of the frames, all four fields right
