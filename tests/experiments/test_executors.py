"""Every executor gives the same records; a worker that reuses its solvers gives a fresh one's."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind, Outcome, execute
from vlm_case.experiments.runs import RunRecord, RunSpec, execute_run, plan_user_scenarios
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


class _RayNode:
    """One ``ray start --block`` process (a head or a worker node) in its own process group."""

    def __init__(self, arguments: list[str], temp_dir: Path) -> None:
        ray_cli = Path(sys.executable).with_name("ray")
        command = [str(ray_cli), "start", "--block", "--num-cpus", "1", *arguments]
        command += ["--object-store-memory", str(100 * 2**20), "--disable-usage-stats"]
        command += ["--temp-dir", str(temp_dir)] if "--head" in arguments else []
        self.process = subprocess.Popen(
            command,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
            env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0"},
        )

    def _processes(self) -> dict[int, str]:
        """Its processes (its session: the node's daemons and its workers) and their titles."""
        found = {}
        for stat in Path("/proc").glob("[0-9]*/stat"):
            with contextlib.suppress(OSError, IndexError, ValueError):
                fields = stat.read_text().rsplit(")", 1)[1].split()
                if int(fields[3]) == self.process.pid:
                    title = (stat.parent / "cmdline").read_bytes().split(b"\0")[0]
                    found[int(stat.parent.name)] = title.decode(errors="replace")
        return found

    def is_running(self, task: str) -> bool:
        """Whether a worker of this node is executing ``task`` (Ray titles a worker process
        ``ray::<task>`` while it runs one)."""
        return any(title == f"ray::{task}" for title in self._processes().values())

    def kill(self) -> None:
        """SIGKILL every process of the node, workers included (each has its own group)."""
        for pid in self._processes():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        self.process.wait(timeout=30)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _alive_nodes(ray: Any) -> list[str]:
    return [node["NodeID"] for node in ray.nodes() if node["Alive"]]


def test_a_two_node_ray_cluster_spreads_the_runs_and_survives_losing_a_node(
    tmp_path: Path, plan_of: Callable[[tuple[int, ...]], list[RunSpec]]
) -> None:
    """A head and a second node, each a ``ray start`` process with one CPU: the sweep uses
    both; the second node is killed (every process of it, SIGKILL) after it finished a run and
    while it runs another; every run is stored once, none fails, and the records are the
    ones this process stores."""
    ray = pytest.importorskip("ray")
    runs = plan_of((3, 4))  # eight runs
    temp_dir = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths
    port = _free_port()
    address = f"127.0.0.1:{port}"
    head = _RayNode(["--head", "--port", str(port), "--include-dashboard=false"], temp_dir)
    second: _RayNode | None = None
    try:
        deadline = time.monotonic() + 120
        while True:  # the head takes a few seconds to listen
            try:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
                break
            except ConnectionError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(1.0)
        head_id = _alive_nodes(ray)[0]
        second = _RayNode(["--address", address], temp_dir)
        while len(_alive_nodes(ray)) < 2:
            assert time.monotonic() < deadline, "the second node did not join"
            time.sleep(0.5)
        (second_id,) = set(_alive_nodes(ray)) - {head_id}
        ray.shutdown()  # the sweep joins the cluster by its address, as --address does

        killed_after: list[str] = []

        def execute_then_kill(*args: Any, **kwargs: Any) -> Iterator[Outcome]:
            for done, outcome in enumerate(execute(*args, **kwargs), start=1):
                if not killed_after and second_id[:8] in outcome.where and done < len(runs) - 1:
                    assert second is not None
                    while not second.is_running("_execute_on_node"):  # its next run
                        assert time.monotonic() < deadline + 60, "the second node ran no more"
                        time.sleep(0.05)
                    second.kill()
                    killed_after.append(outcome.spec.key)
                yield outcome

        with pytest.MonkeyPatch.context() as patch:
            patch.setattr("vlm_case.experiments.sweep.execute", execute_then_kill)
            summary = run_sweep(
                runs, tmp_path / "cluster", executor=ExecutorKind.RAY, address=address
            )
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for node in (second, head):
            if node is not None:
                node.kill()
        shutil.rmtree(temp_dir, ignore_errors=True)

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
