"""Shared test configuration: hypothesis profiles (``HYPOTHESIS_PROFILE=thorough`` for more)
and a 320x180 renderer, skipped (or failed, with ``VLM_CASE_REQUIRE_RENDERER=1`` as in CI)
where no EGL context can be made."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError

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
