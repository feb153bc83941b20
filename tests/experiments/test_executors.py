"""Every executor gives the same records; a worker that reuses its solvers gives a fresh one's."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments import executors
from vlm_case.experiments.executors import ExecutorKind, Outcome, execute
from vlm_case.experiments.local_cluster import local_cluster
from vlm_case.experiments.runs import (
    RunFailure,
    RunRecord,
    RunSpec,
    execute_run,
    plan_user_scenarios,
)
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import run_sweep
from vlm_case.scenarios.scenario_file import load_scenarios

WALL_CLOCK_COLUMNS = {"solve_time_s"}
"""Log columns that measure the machine, not the run."""


@pytest.fixture
def plan_of(
    scenario_file: Path, oracle_config: VlmCaseConfig
) -> Callable[[tuple[int, ...]], list[RunSpec]]:
    """Short runs for the given seeds: two scenarios, an MPC and VLM-MPC."""
    specs = load_scenarios(scenario_file)
    return lambda seeds: plan_user_scenarios(specs, ("case-mpc", "vlm-mpc"), seeds, oracle_config)


@pytest.fixture
def plan(plan_of: Callable[[tuple[int, ...]], list[RunSpec]]) -> list[RunSpec]:
    """Four short runs: two scenarios, an MPC and VLM-MPC, one seed."""
    return plan_of((3,))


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


def test_a_two_node_ray_cluster_spreads_the_runs_and_survives_losing_a_node(
    tmp_path: Path, plan_of: Callable[[tuple[int, ...]], list[RunSpec]]
) -> None:
    """A head and a second node, each a ``ray start`` process with one CPU: the sweep uses
    both; the second node is killed (every process of it, SIGKILL) after it finished a run and
    while it runs another; every run is stored once, none fails, and the records are the
    ones this process stores."""
    pytest.importorskip("ray")
    runs = plan_of((3, 4))  # eight runs
    killed_after: list[str] = []
    with local_cluster([1, 1]) as (address, (_, second)):

        def execute_then_kill(*args: Any, **kwargs: Any) -> Iterator[Outcome]:
            for done, outcome in enumerate(execute(*args, **kwargs), start=1):
                if not killed_after and second.node_id[:8] in outcome.where:
                    assert done < len(runs) - 1, "the second node finished no run early enough"
                    deadline = time.monotonic() + 60
                    while not second.is_running("_execute_on_node"):  # its next run
                        assert time.monotonic() < deadline, "the second node ran no more"
                        time.sleep(0.05)
                    second.kill()
                    killed_after.append(outcome.spec.key)
                yield outcome

        with pytest.MonkeyPatch.context() as patch:
            patch.setattr("vlm_case.experiments.sweep.execute", execute_then_kill)
            summary = run_sweep(
                runs, tmp_path / "cluster", executor=ExecutorKind.RAY, address=address
            )

    assert killed_after, "the second node finished no run before the sweep's last two"
    assert summary.errors == []
    assert summary.executed == len(runs)
    assert sum(summary.nodes.values()) == len(runs)
    assert len(summary.nodes) == 2  # the second node's finished runs, the head's the rest
    serial = run_sweep(runs, tmp_path / "serial", workers=1, progress=False)
    assert serial.errors == []
    reference, clustered = _contents(tmp_path / "serial"), _contents(tmp_path / "cluster")
    assert clustered.keys() == reference.keys() == {spec.key for spec in runs}
    for key, (record, log) in reference.items():
        assert clustered[key][0] == record
        assert _same(clustered[key][1], log)
    with ResultStore(tmp_path / "cluster", read_only=True) as store:
        assert len(store.records()) == len(runs)  # nothing stored twice


def test_a_sweep_summary_names_the_nodes_only_when_there_are_several() -> None:
    from vlm_case.cli.experiment_cmd import sweep_text
    from vlm_case.experiments.sweep import SweepSummary

    def text(nodes: dict[str, int]) -> str:
        summary = SweepSummary(Path("s"), planned=3, skipped=0, executed=3, unsuccessful=0)
        return sweep_text(replace(summary, nodes=nodes), 3)

    assert "runs per node" not in text({"local": 3})
    spread = text({"10.0.0.1 aaaaaaaa": 2, "10.0.0.2 bbbbbbbb": 1})
    assert "runs per node: 2 on 10.0.0.1 aaaaaaaa, 1 on 10.0.0.2 bbbbbbbb" in spread


class _PoolThatBreaksOnce:
    """Stands in for the process pool: answers each submitted run at once with a stand-in
    record (nothing is driven), except that the second submission finds the pool broken (a
    worker died after the last wait)."""

    submissions = 0

    def __init__(self, **_: object) -> None:
        pass

    def __enter__(self) -> _PoolThatBreaksOnce:
        return self

    def __exit__(self, *_: object) -> None:
        pass

    def submit(self, function: Callable[[RunSpec], object], spec: RunSpec) -> Future[object]:
        del function  # nothing is driven
        type(self).submissions += 1
        if type(self).submissions == 2:
            raise BrokenProcessPool("a child process terminated abruptly")
        future: Future[object] = Future()
        future.set_result(RunFailure(spec.key, "stand-in", ""))
        return future


def test_a_pool_found_broken_when_submitting_loses_no_run_and_runs_none_twice(
    plan: list[RunSpec], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A worker killed between one run's end and the next submission used to end the sweep
    # with BrokenProcessPool; the run not yet submitted goes to the next pool instead.
    monkeypatch.setattr(_PoolThatBreaksOnce, "submissions", 0)
    monkeypatch.setattr(executors, "ProcessPoolExecutor", _PoolThatBreaksOnce)
    outcomes = list(executors.run_local(plan, workers=2))
    assert _PoolThatBreaksOnce.submissions == len(plan) + 1
    assert sorted(o.spec.key for o in outcomes) == sorted(spec.key for spec in plan)
