"""Shared test configuration: hypothesis profiles (``HYPOTHESIS_PROFILE=thorough`` for more)
a 320x180 renderer, skipped (or failed, with ``VLM_CASE_REQUIRE_RENDERER=1`` as in CI)
where no EGL context can be made; a tiny offline VLM; a short course and a small YAML
scenario file."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError
from vlm_case.sim.route import read_route_csv, write_route_csv

settings.register_profile(
    "default", max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "thorough", max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


@pytest.fixture(scope="session")
def renderer() -> Iterator[Renderer]:
    try:
        camera = Renderer(320, 180)
    except RendererUnavailableError as error:
        if os.environ.get("VLM_CASE_REQUIRE_RENDERER"):
            raise
        pytest.skip(f"no headless OpenGL here: {error}")
    yield camera
    camera.close()


@pytest.fixture(scope="session")
def tiny_vlm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny Qwen3-VL checkpoint folder built offline (skipped without the vlm extra)."""
    pytest.importorskip("transformers")
    pytest.importorskip("peft")
    from tests.tiny_vlm import build_tiny_qwen3_vl

    return build_tiny_qwen3_vl(tmp_path_factory.mktemp("tiny-qwen3-vl"))


SHORT_ROUTE_M = 120.0


@pytest.fixture(scope="session")
def short_route_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 120 m of the Town03 route (a straight and the start of its arc) as a CSV."""
    from importlib import resources

    text = resources.files("vlm_case.sim").joinpath("data", "town03_route.csv").read_text()
    samples = read_route_csv("town03", text=text)
    keep = samples["s_m"] <= SHORT_ROUTE_M
    path = tmp_path_factory.mktemp("routes") / "short.csv"
    write_route_csv({name: np.asarray(column)[keep] for name, column in samples.items()}, path)
    return path


@pytest.fixture
def scenario_file(tmp_path: Path, short_route_csv: Path) -> Path:
    """Two user scenarios on the short course: dry then snow, and a braking lead."""
    path = tmp_path / "scenarios.yaml"
    path.write_text(
        f"""scenarios:
  - id: short-dry-then-snow
    route: {{csv: {short_route_csv}}}
    condition: N1
    target_speed_kph: 40
    surfaces: [{{from_m: 60, surface: snow}}]
  - id: short-lead-brake
    route: {{csv: {short_route_csv}}}
    condition: C1
    target_speed_kph: 40
    lead: {{profile: brake_to_stop, speed_kph: 30}}
""",
        encoding="utf-8",
    )
    return path
