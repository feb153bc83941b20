"""A shared 320x180 renderer; skipped (or failed, in CI) where no EGL context can be made."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest

from vlm_case.sim.camera.renderer import Renderer, RendererUnavailableError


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
