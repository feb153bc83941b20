"""Termination rules, metrics helpers and the run files on disk."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from vlm_case.control.pure_pursuit import PurePursuitController
from vlm_case.loop.episode import run_episode
from vlm_case.loop.metrics import time_to_collision_s
from vlm_case.loop.outcome import Outcome, StepFacts, classify_step
from vlm_case.loop.storage import RunFileError, read_run, write_run
from vlm_case.sim.route import load_route
from vlm_case.sim.scenario import make_scenario

FREE = StepFacts(
    footprint_clearance_m=0.5,
    heading_error_rad=0.0,
    gap_m=math.inf,
    ego_speed_mps=20.0,
    lead_speed_mps=0.0,
    lead_stopping=False,
    on_route=True,
    route_completed=False,
)


def _facts(**changes: object) -> StepFacts:
    return dataclasses.replace(FREE, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({}, None),
        ({"gap_m": 0.0}, Outcome.COLLISION),
        ({"gap_m": -0.1, "footprint_clearance_m": -1.0}, Outcome.COLLISION),
        ({"footprint_clearance_m": -0.01}, Outcome.LANE_DEPARTURE),
        ({"heading_error_rad": -0.6}, Outcome.HEADING_ERROR),
        ({"gap_m": 2.0, "ego_speed_mps": 0.0}, Outcome.UNSAFE_STOP),
        ({"gap_m": 4.0, "ego_speed_mps": 0.0, "lead_stopping": True}, Outcome.SUCCESS),
        ({"gap_m": 4.0, "ego_speed_mps": 0.0, "lead_stopping": True, "on_route": False}, None),
        ({"route_completed": True}, Outcome.SUCCESS),
    ],
)
def test_termination_rules(changes: dict[str, object], expected: Outcome | None) -> None:
    assert classify_step(_facts(**changes), standstill_gap_m=3.0) is expected


def test_ttc_counts_only_closing() -> None:
    ttc = time_to_collision_s(np.array([20.0, 20.0, np.inf]), np.array([5.0, -1.0, 5.0]))
    assert ttc[0] == pytest.approx(4.0)
    assert np.isinf(ttc[1:]).all()


@pytest.fixture(scope="module")
def stored(tmp_path_factory: pytest.TempPathFactory) -> Path:
    route = load_route("town03")
    result = run_episode(
        make_scenario("town03", "C2", 40.0), PurePursuitController(route), route=route
    )
    return write_run(result, tmp_path_factory.mktemp("run"), {"note": "test"})


def test_run_files_round_trip(stored: Path) -> None:
    run = read_run(stored)
    assert run.summary["outcome"] in {str(o) for o in Outcome}
    assert run.config == {"note": "test"}
    assert len(run.log["time_s"]) > 10
    assert not list(stored.glob(".*partial"))


def test_corrupt_run_files_are_reported(stored: Path, tmp_path: Path) -> None:
    with pytest.raises(RunFileError, match=r"no log\.parquet"):
        read_run(tmp_path)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "log.parquet").write_bytes((stored / "log.parquet").read_bytes()[:100])
    good = json.loads((stored / "summary.json").read_text())
    (broken / "summary.json").write_text(json.dumps(good))
    with pytest.raises(RunFileError, match="not a Parquet file"):
        read_run(broken)
    (broken / "summary.json").write_text(json.dumps({"outcome": "success"}))
    with pytest.raises(RunFileError, match="missing scenario_id"):
        read_run(broken)
    (broken / "summary.json").write_text(json.dumps({**good, "outcome": "won"}))
    with pytest.raises(RunFileError, match="unknown outcome 'won'"):
        read_run(broken)
    (broken / "summary.json").write_text("{not json")
    with pytest.raises(RunFileError, match="not valid JSON"):
        read_run(broken)
