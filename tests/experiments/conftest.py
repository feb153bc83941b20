"""Shared pieces of the experiment tests: a configuration with the oracle context."""

from __future__ import annotations

from dataclasses import replace

import pytest

from vlm_case.config import VlmCaseConfig


@pytest.fixture(scope="session")
def oracle_config() -> VlmCaseConfig:
    """The defaults with the oracle context (no camera: fast, and independent of rendering)."""
    default = VlmCaseConfig()
    return replace(default, context=replace(default.context, backend="oracle"))
