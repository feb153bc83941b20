"""Shared pieces of the experiment tests: a short course and a small YAML scenario file."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.sim.route import read_route_csv, write_route_csv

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


@pytest.fixture(scope="session")
def oracle_config() -> VlmCaseConfig:
    """The defaults with the oracle context (no camera: fast, and independent of rendering)."""
    default = VlmCaseConfig()
    return replace(default, context=replace(default.context, backend="oracle"))
