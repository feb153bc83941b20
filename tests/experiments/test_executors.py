"""Every executor gives the same records; a worker that reuses its solvers gives a fresh one's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.runs import RunRecord, RunSpec, execute_run, plan_user_scenarios
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import run_sweep
from vlm_case.scenarios.scenario_file import load_scenarios

WALL_CLOCK_COLUMNS = {"solve_time_s"}
"""Log columns that measure the machine, not the run."""


@pytest.fixture
def plan(scenario_file: Path, oracle_config: VlmCaseConfig) -> list[RunSpec]:
    """Four short runs: two scenarios, an MPC and VLM-MPC, one seed."""
    specs = load_scenarios(scenario_file)
    return plan_user_scenarios(specs, ("case-mpc", "vlm-mpc"), (3,), oracle_config)


def _contents(store_path: Path) -> dict[str, tuple[dict[str, object], dict[str, np.ndarray]]]:
    with ResultStore(store_path, read_only=True) as store:
        out = {}
        for record in store.records():
            record.pop("timings")
            log = {k: v for k, v in store.log(record["key"]).items() if k not in WALL_CLOCK_COLUMNS}
            out[record["key"]] = (record, log)
        return out


def _same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    """Bit-for-bit equal columns (NaN where the other has NaN)."""
    return a.keys() == b.keys() and all(
        np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f") for k in a
    )


def test_local_pool_ray_and_this_process_store_identical_records(
    tmp_path: Path, plan: list[RunSpec]
) -> None:
    pytest.importorskip("ray")
    serial = run_sweep(plan, tmp_path / "serial", workers=1, progress=False)
    pool = run_sweep(plan, tmp_path / "pool", workers=2, progress=False)
    ray = run_sweep(plan, tmp_path / "ray", executor=ExecutorKind.RAY, workers=2, progress=False)
    for summary in (serial, pool, ray):
        assert summary.errors == []
        assert summary.executed == len(plan)
    reference = _contents(tmp_path / "serial")
    assert set(reference) == {spec.key for spec in plan}
    for other in ("pool", "ray"):
        contents = _contents(tmp_path / other)
        assert contents.keys() == reference.keys()
        for key, (record, log) in reference.items():
            assert contents[key][0] == record
            assert _same(contents[key][1], log)


def test_a_reused_solver_drives_as_a_fresh_one(plan: list[RunSpec]) -> None:
    first, second = execute_run(plan[0]), execute_run(plan[1])
    again = execute_run(plan[0])  # this process has solved plan[1] in between
    for result in (first, second, again):
        assert isinstance(result, RunRecord)
    assert isinstance(first, RunRecord)
    assert isinstance(again, RunRecord)
    assert again.summary == first.summary
    assert again.log_parquet != b""
