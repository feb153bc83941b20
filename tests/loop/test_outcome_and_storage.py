"""Termination rules, metrics helpers and the run files on disk."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.hostile import snapshot
from vlm_case.config import VlmCaseConfig, load_config
from vlm_case.episode.compose import run_episode
from vlm_case.episode.result import EpisodeResult
from vlm_case.episode.storage import (
    RunFileError,
    read_run,
    run_directory,
    write_run,
    write_run_files,
)
from vlm_case.loop.log_schema import COLUMN_KINDS, LOG_COLUMNS, LOG_SCHEMA_VERSION, ColumnKind
from vlm_case.loop.metrics import time_to_collision_s
from vlm_case.loop.outcome import Outcome, StepFacts, classify_step, paper_failure
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.sim.route import load_route

FREE = StepFacts(
    footprint_clearance_m=0.5,
    heading_error_rad=0.0,
    lateral_offset_m=0.1,
    lane_width_m=3.5,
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


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"footprint_clearance_m": -0.2, "lateral_offset_m": 1.0}, None),  # a corner is out
        ({"lateral_offset_m": -1.75}, Outcome.LANE_DEPARTURE),  # the reference point is out
        ({"heading_error_rad": 0.6, "footprint_clearance_m": -0.5}, Outcome.HEADING_ERROR),
        ({"gap_m": -0.1, "lateral_offset_m": 2.0}, Outcome.COLLISION),
    ],
)
def test_the_papers_end_of_a_failed_run(
    changes: dict[str, object], expected: Outcome | None
) -> None:
    assert paper_failure(_facts(**changes)) is expected


def test_ttc_counts_only_closing() -> None:
    ttc = time_to_collision_s(np.array([20.0, 20.0, np.inf]), np.array([5.0, -1.0, 5.0]))
    assert ttc[0] == pytest.approx(4.0)
    assert np.isinf(ttc[1:]).all()


@pytest.fixture(scope="module")
def result() -> EpisodeResult:
    route = load_route("town03")
    return run_episode(paper_scenario("town03", "C2", 40.0), route=route)


@pytest.fixture
def stored(result: EpisodeResult, tmp_path: Path) -> Path:
    return write_run(result, tmp_path / "run")


def test_run_files_round_trip(stored: Path, result: EpisodeResult) -> None:
    run = read_run(stored)
    assert run.summary["outcome"] == str(result.outcome)
    assert run.summary["log_schema_version"] == LOG_SCHEMA_VERSION
    assert load_config_text(stored) == result.config
    for name in LOG_COLUMNS:
        assert run.log[name].dtype == result.log[name].dtype, name
        if COLUMN_KINDS[name] is ColumnKind.FLOAT:
            np.testing.assert_array_equal(run.log[name], result.log[name])
        else:
            assert list(run.log[name]) == list(result.log[name])
    assert sorted(p.name for p in stored.parent.iterdir()) == ["run"]  # no staging left


def load_config_text(directory: Path) -> VlmCaseConfig:
    return load_config(directory / "config.yaml")


def test_an_existing_folder_is_refused_unless_overwritten(
    stored: Path, result: EpisodeResult
) -> None:
    first = read_run(stored).summary["run_id"]
    with pytest.raises(RunFileError, match="already exists"):
        write_run(result, stored)
    (stored / "run.png").write_bytes(b"a stale figure")
    write_run(result, stored, overwrite=True)
    assert read_run(stored).summary["run_id"] != first
    assert not (stored / "run.png").exists()  # the whole folder was replaced


def test_only_run_folders_are_replaced(result: EpisodeResult, tmp_path: Path) -> None:
    precious = tmp_path / "home"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    with pytest.raises(RunFileError, match="did not write"):
        write_run(result, precious, overwrite=True)
    assert (precious / "thesis.tex").read_text() == "years of work"
    a_file = tmp_path / "file"
    a_file.write_text("x")
    with pytest.raises(RunFileError, match="not a folder"):
        write_run(result, a_file)
    with pytest.raises(RunFileError, match="a parent is a file"):
        write_run(result, a_file / "run")


def _users_folder(root: Path) -> Path:
    """A folder of a user's that happens to hold files named like a run's."""
    folder = root / "home"
    (folder / "sub").mkdir(parents=True)
    (folder / "thesis.tex").write_text("years of work")
    (folder / "sub" / "n.txt").write_text("notes")
    (folder / "summary.json").write_text('{"mine": true}')
    (folder / "log.parquet").write_bytes(b"not a log")
    return folder


@pytest.mark.parametrize(
    "variant", ["as is", "only run names", "a forged summary", "a run plus a file"]
)
def test_overwrite_never_deletes_a_folder_the_tool_did_not_write(
    result: EpisodeResult, stored: Path, tmp_path: Path, variant: str
) -> None:
    folder = _users_folder(tmp_path)
    if variant == "only run names":  # nothing but run-named files, not written by the tool
        for name in ("thesis.tex", "sub/n.txt", "sub"):
            path = folder / name
            path.rmdir() if path.is_dir() else path.unlink()
        (folder / "config.yaml").write_text("mine: 1\n")
    elif variant == "a forged summary":  # a summary naming a run, but not this config
        for name in ("thesis.tex", "sub/n.txt", "sub", "summary.json", "log.parquet"):
            path = folder / name
            path.rmdir() if path.is_dir() else path.unlink()
        for name in ("log.parquet", "config.yaml"):
            (folder / name).write_bytes((stored / name).read_bytes())
        summary = json.loads((stored / "summary.json").read_text())
        (folder / "summary.json").write_text(json.dumps({**summary, "config_sha256": "0" * 64}))
    elif variant == "a run plus a file":  # the tool's run, with a user's file put beside it
        shutil.rmtree(folder)
        shutil.copytree(stored, folder)
        (folder / "notes.md").write_text("my notes on this run")
    before = snapshot(folder)
    with pytest.raises(RunFileError, match="refusing to replace it"):
        write_run(result, folder, overwrite=True)
    assert snapshot(folder) == before
    assert sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(".")) == []


def test_a_folder_that_changes_during_the_run_is_left_as_it_is(
    stored: Path, result: EpisodeResult
) -> None:
    def write_while_the_user_adds_a_file() -> None:
        with run_directory(stored, overwrite=True) as staging:
            write_run_files(result, staging)
            (stored / "draft.txt").write_text("written while the run ran")

    with pytest.raises(RunFileError, match="changed while the run ran"):
        write_while_the_user_adds_a_file()
    assert (stored / "draft.txt").read_text() == "written while the run ran"
    assert read_run(stored).summary["run_id"]  # the old run, whole
    assert sorted(p.name for p in stored.parent.iterdir()) == ["run"]


def test_a_failed_write_leaves_the_old_run_whole(stored: Path, result: EpisodeResult) -> None:
    before = read_run(stored).summary["run_id"]

    def write_then_crash() -> None:
        with run_directory(stored, overwrite=True) as staging:
            write_run_files(result, staging)
            raise RuntimeError("killed")

    with pytest.raises(RuntimeError, match="killed"):
        write_then_crash()
    assert read_run(stored).summary["run_id"] == before
    assert sorted(p.name for p in stored.parent.iterdir()) == ["run"]


def test_a_folder_that_mixes_two_runs_is_refused(stored: Path, result: EpisodeResult) -> None:
    other = write_run(result, stored.parent / "other")
    original_log = (stored / "log.parquet").read_bytes()
    (stored / "log.parquet").write_bytes((other / "log.parquet").read_bytes())
    with pytest.raises(RunFileError, match="belongs to another run"):
        read_run(stored)  # another run's log beside this run's summary
    (stored / "log.parquet").write_bytes(original_log)
    (stored / "summary.json").write_bytes((other / "summary.json").read_bytes())
    with pytest.raises(RunFileError, match="belongs to another run"):
        read_run(stored)  # another run's summary beside this run's log


def test_a_killed_overwrite_leaves_the_old_run(stored: Path) -> None:
    before = read_run(stored).summary["run_id"]
    code = (
        "import sys, time\n"
        "from pathlib import Path\n"
        "from vlm_case.episode.compose import run_episode\n"
        "from vlm_case.episode.storage import run_directory, write_run_files\n"
        "from vlm_case.scenarios.catalogue import paper_scenario\n"
        "result = run_episode(paper_scenario('town03', 'N1', 40.0))\n"
        "with run_directory(Path(sys.argv[1]), overwrite=True) as staging:\n"
        "    write_run_files(result, staging)\n"
        "    print('written', flush=True)\n"
        "    time.sleep(60)\n"
    )
    with subprocess.Popen(
        [sys.executable, "-c", code, str(stored)], stdout=subprocess.PIPE, text=True
    ) as child:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "written"
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    assert read_run(stored).summary["run_id"] == before  # the old run, whole
    leftovers = [p.name for p in stored.parent.iterdir() if p.name != "run"]
    assert leftovers
    assert all(".staging-" in name for name in leftovers)
    with run_directory(stored, overwrite=True):
        pass  # the next writer clears what the killed one left
    assert [p.name for p in stored.parent.iterdir()] == ["run"]


def test_logs_of_another_schema_version_are_refused(stored: Path) -> None:
    table = pq.read_table(stored / "log.parquet")
    metadata = dict(table.schema.metadata)
    metadata[b"vlm_case.log_schema_version"] = b"1"
    pq.write_table(table.replace_schema_metadata(metadata), stored / "log.parquet")
    with pytest.raises(RunFileError, match="log schema version 1"):
        read_run(stored)


def test_corrupt_run_files_are_reported(stored: Path, tmp_path: Path) -> None:
    with pytest.raises(RunFileError, match=r"no log\.parquet"):
        read_run(tmp_path)
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in ("summary.json", "config.yaml"):
        (broken / name).write_bytes((stored / name).read_bytes())
    (broken / "log.parquet").write_bytes((stored / "log.parquet").read_bytes()[:100])
    good = json.loads((stored / "summary.json").read_text())
    with pytest.raises(RunFileError, match="not a Parquet file"):
        read_run(broken)
    (broken / "log.parquet").write_bytes((stored / "log.parquet").read_bytes())
    (broken / "summary.json").write_text(json.dumps({"outcome": "success"}))
    with pytest.raises(RunFileError, match="missing scenario_id"):
        read_run(broken)
    (broken / "summary.json").write_text(json.dumps({**good, "outcome": "won"}))
    with pytest.raises(RunFileError, match="unknown outcome 'won'"):
        read_run(broken)
    (broken / "summary.json").write_text("{not json")
    with pytest.raises(RunFileError, match="not valid JSON"):
        read_run(broken)
    (broken / "summary.json").write_text(json.dumps(good))
    (broken / "config.yaml").write_text("envelope: {}\n")
    with pytest.raises(RunFileError, match="is not the configuration of this run"):
        read_run(broken)
