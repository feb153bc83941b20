"""The result store loses nothing: whole records, no duplicates, resumable, version-checked."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.runs import RunRecord, RunSpec, execute_run, plan_user_scenarios
from vlm_case.experiments.store import DB_FILE, LOGS_DIR, ResultStore, StoreError
from vlm_case.experiments.sweep import run_sweep
from vlm_case.scenarios.scenario_file import load_scenarios


@pytest.fixture(scope="module")
def record(tmp_path_factory: pytest.TempPathFactory, short_route_csv: Path) -> RunRecord:
    """One finished run (pure pursuit on the short course)."""
    from dataclasses import replace

    path = tmp_path_factory.mktemp("scenario") / "s.yaml"
    path.write_text(
        f"scenarios:\n  - id: short\n    route: {{csv: {short_route_csv}}}\n"
        "    condition: N1\n    target_speed_kph: 40\n",
        encoding="utf-8",
    )
    default = VlmCaseConfig()
    config = replace(default, context=replace(default.context, backend="oracle"))
    (spec,) = plan_user_scenarios(load_scenarios(path), ("pure-pursuit",), (0,), config)
    result = execute_run(spec)
    assert isinstance(result, RunRecord)
    return result


def test_a_record_round_trips(tmp_path: Path, record: RunRecord) -> None:
    with ResultStore(tmp_path / "store") as store:
        assert store.add(record)
        assert not store.add(record)  # stored once
        assert len(store) == 1
    with ResultStore(tmp_path / "store", read_only=True) as store:
        (stored,) = store.records()
        assert stored["key"] == record.key
        assert stored["outcome"] == record.summary["outcome"]
        assert stored["timings"] == record.timings
        log = store.log(record.key)
        assert len(log["s_m"]) > 100
        assert store.config_yaml(record.key) == record.config_yaml
        assert store.records({"nothing"}) == []


def test_a_log_that_is_not_the_recorded_one_is_refused(tmp_path: Path, record: RunRecord) -> None:
    with ResultStore(tmp_path / "store") as store:
        store.add(record)
    log = tmp_path / "store" / LOGS_DIR / f"{record.key}.parquet"
    log.write_bytes(log.read_bytes()[:-10])
    with (
        ResultStore(tmp_path / "store", read_only=True) as store,
        pytest.raises(StoreError, match="digest differs"),
    ):
        store.log(record.key)
    log.unlink()
    with ResultStore(tmp_path / "store", read_only=True) as store:
        with pytest.raises(StoreError, match="missing"):
            store.log(record.key)
        with pytest.raises(StoreError, match="no run"):
            store.log("0" * 24)


def test_a_store_of_another_version_is_refused(tmp_path: Path, record: RunRecord) -> None:
    with ResultStore(tmp_path / "store") as store:
        store.add(record)
    database = duckdb.connect(str(tmp_path / "store" / DB_FILE))
    database.execute("UPDATE meta SET value = '0' WHERE name = 'schema_version'")
    database.close()
    with pytest.raises(StoreError, match=r"schema version 0.*reads version 2.*no migration"):
        ResultStore(tmp_path / "store")


def test_a_version_1_store_is_migrated(tmp_path: Path, record: RunRecord) -> None:
    with ResultStore(tmp_path / "store") as store:
        store.add(record)
    database = duckdb.connect(str(tmp_path / "store" / DB_FILE))
    database.execute("DROP TABLE sweeps")  # what version 1 wrote
    database.execute("UPDATE meta SET value = '1' WHERE name = 'schema_version'")
    database.close()
    with pytest.raises(StoreError, match="open it once for writing"):
        ResultStore(tmp_path / "store", read_only=True)
    with ResultStore(tmp_path / "store") as store:
        assert store.keys() == {record.key}  # its runs are kept
        assert store.sweeps() == []
        assert store.log(record.key)["s_m"].size > 0
    with ResultStore(tmp_path / "store", read_only=True) as store:
        assert len(store) == 1


def test_what_is_not_a_store_is_refused(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x", encoding="utf-8")
    with pytest.raises(StoreError, match="is a file"):
        ResultStore(tmp_path / "file")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "notes.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(StoreError, match="not a vlm-case store"):
        ResultStore(tmp_path / "folder")
    assert (tmp_path / "folder" / "notes.txt").read_text(encoding="utf-8") == "mine"
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / DB_FILE).write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError):
        ResultStore(tmp_path / "bad")
    with pytest.raises(StoreError, match=f"no {DB_FILE}"):
        ResultStore(tmp_path / "new", read_only=True)


def test_a_second_writer_is_told(tmp_path: Path) -> None:
    with ResultStore(tmp_path / "store"):
        code = (
            "import sys\nfrom vlm_case.experiments.store import ResultStore, StoreError\n"
            f"try:\n    ResultStore({str(tmp_path / 'store')!r})\n"
            "except StoreError as e:\n    print(e); sys.exit(3)\n"
        )
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 3, out.stderr
    assert "another process" in out.stdout


def test_an_orphan_log_is_ignored_and_replaced(tmp_path: Path, record: RunRecord) -> None:
    logs = tmp_path / "store" / LOGS_DIR
    with ResultStore(tmp_path / "store") as store:
        (logs / f"{record.key}.parquet").write_bytes(b"half a log")  # a killed writer's
        (logs / ".x.tmp").write_bytes(b"temporary")
        assert store.orphan_logs() == [logs / f"{record.key}.parquet"]
        assert store.keys() == set()
        store.add(record)
        assert store.log(record.key)["s_m"].size > 0
    with ResultStore(tmp_path / "store"):
        assert not list(logs.glob(".*.tmp"))


def _sweep_command(scenarios: Path, store: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "vlm_case",
        "experiment",
        "run",
        "--scenarios",
        str(scenarios),
        "--controllers",
        "pure-pursuit",
        "--seeds",
        "0",
        "1",
        "2",
        "3",
        "4",
        "5",
        "--context",
        "oracle",
        "--workers",
        "1",
        "--store",
        str(store),
        "--json",
    ]


def test_a_killed_sweep_loses_only_runs_in_flight_and_resumes(
    tmp_path: Path, scenario_file: Path
) -> None:
    store = tmp_path / "store"
    command = _sweep_command(scenario_file, store)
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120.0
    logs = store / LOGS_DIR
    while time.monotonic() < deadline and process.poll() is None:
        if logs.is_dir() and len(list(logs.glob("*.parquet"))) >= 3:
            break
        time.sleep(0.05)
    assert process.poll() is None, "the sweep finished before it could be killed"
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    with ResultStore(store) as opened:
        kept = opened.records()
        assert 2 <= len(kept) < 12
        for run in kept:  # every record is whole: its log is there and is its own
            assert opened.log(run["key"])["s_m"].size > 0
    done = subprocess.run(command, capture_output=True, text=True, check=True)
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["planned"] == 12
    assert report["skipped"] == len(kept)
    assert report["executed"] == 12 - len(kept)
    with ResultStore(store, read_only=True) as opened:
        keys = [run["key"] for run in opened.records()]
        assert len(keys) == len(set(keys)) == 12
        assert not opened.orphan_logs()
    again = subprocess.run(command, capture_output=True, text=True, check=True)
    assert json.loads(again.stdout.strip().splitlines()[-1])["executed"] == 0


def test_a_run_that_raises_is_reported_not_stored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vlm_case.experiments.runs as runs

    def broken(spec: RunSpec) -> RunRecord:
        raise RuntimeError(f"solver library missing for {spec.controller}")

    monkeypatch.setattr(runs, "_execute", broken)
    from dataclasses import replace

    from vlm_case.scenarios.catalogue import paper_spec

    config = VlmCaseConfig()
    config = replace(config, context=replace(config.context, backend="oracle"))
    plan = runs.plan_runs([paper_spec("town03", "N1", 40.0)], ("pure-pursuit",), (0,), config)
    summary = run_sweep(plan, tmp_path / "store", workers=1, progress=False)
    assert summary.executed == 0
    with ResultStore(tmp_path / "store", read_only=True) as store:
        (history,) = store.sweeps()
    assert (history["planned"], history["executed"], history["errors"]) == (1, 0, 1)
    assert [failure.error for failure in summary.errors] == [
        "RuntimeError: solver library missing for pure-pursuit"
    ]
    with ResultStore(tmp_path / "store", read_only=True) as store:
        assert len(store) == 0


def test_a_resume_runs_again_what_lost_its_log(
    tmp_path: Path, scenario_file: Path, oracle_config: VlmCaseConfig
) -> None:
    """A store whose log files were deleted or replaced is not trusted on resume: those runs
    are run again and their records replaced; the intact ones are skipped."""
    plan = plan_user_scenarios(
        load_scenarios(scenario_file), ("pure-pursuit",), (0,), oracle_config
    )
    store_path = tmp_path / "store"
    first = run_sweep(plan, store_path, workers=1, progress=False)
    assert (first.executed, first.repaired) == (2, 0)
    logs = store_path / LOGS_DIR
    deleted, replaced = sorted(spec.key for spec in plan)
    original = {key: (logs / f"{key}.parquet").read_bytes() for key in (deleted, replaced)}
    (logs / f"{deleted}.parquet").unlink()
    (logs / f"{replaced}.parquet").write_bytes(original[deleted])  # another run's log
    with ResultStore(store_path, read_only=True) as store:
        assert store.lost_keys() == {deleted, replaced}
    again = run_sweep(plan, store_path, workers=1, progress=False)
    assert (again.planned, again.skipped, again.executed, again.repaired) == (2, 0, 2, 2)
    with ResultStore(store_path, read_only=True) as store:
        assert len(store) == 2
        assert store.lost_keys() == set()
        for key in (deleted, replaced):
            assert store.log(key)["s_m"].size > 0
    import pyarrow as pa
    import pyarrow.parquet as pq

    for key in (deleted, replaced):  # the same run again: the same trajectory (wall times differ)
        now = pq.read_table(logs / f"{key}.parquet")["s_m"]
        assert now.equals(pq.read_table(pa.BufferReader(original[key]))["s_m"])
    last = run_sweep(plan, store_path, workers=1, progress=False)
    assert (last.skipped, last.executed, last.repaired) == (2, 0, 0)


def _damaged(root: Path, record: RunRecord, how: str) -> Path:
    """A store damaged in one way: its database emptied, garbled or cut in half, or one run's
    summary replaced by an empty or a non-JSON one."""
    store = root / "store"
    with ResultStore(store) as opened:
        opened.add(record)
    database = store / DB_FILE
    if how == "zero-byte":
        database.write_bytes(b"")
    elif how == "garbage":
        database.write_bytes(b"not a database " * 4096)
    elif how == "truncated":
        data = database.read_bytes()
        database.write_bytes(data[: len(data) // 2])
    else:
        summary = "{}" if how == "empty-summary" else "{not json"
        with duckdb.connect(str(database)) as db:
            db.execute("UPDATE runs SET summary = ?", [summary])
    return store


@pytest.mark.parametrize(
    ("how", "named"),
    [
        ("zero-byte", "store.duckdb: empty (0 bytes); not a vlm-case store"),
        ("garbage", "store.duckdb: not a DuckDB database; not a vlm-case store"),
        ("truncated", "store.duckdb: damaged"),
        ("empty-summary", "its summary lacks scenario_id"),
        ("non-json-summary", "its summary is not a JSON object"),
    ],
)
def test_a_damaged_store_is_one_line_saying_what_is_wrong(
    tmp_path: Path, record: RunRecord, capsys: pytest.CaptureFixture[str], how: str, named: str
) -> None:
    from vlm_case.cli.main import main

    store = _damaged(tmp_path, record, how)
    before = {path.name: path.read_bytes() for path in store.rglob("*") if path.is_file()}
    code = main(["experiment", "tables", "--store", str(store), "--out", str(tmp_path / "t")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert named in err
    assert "another process" not in err
    assert str(store) in err
    if how.endswith("summary"):
        assert record.key in err
    after = {path.name: path.read_bytes() for path in store.rglob("*") if path.is_file()}
    assert after == before  # reading a store changes nothing in it


def _pool_workers(parent: int) -> list[int]:
    """The pool workers (spawned children) of process ``parent``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
            command = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = next(line.split()[1] for line in status.splitlines() if line.startswith("PPid:"))
        if int(ppid) == parent and b"spawn_main" in command:
            found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_a_worker_killed_mid_sweep_costs_its_runs_a_retry_not_the_sweep(
    tmp_path: Path, scenario_file: Path
) -> None:
    store = tmp_path / "store"
    command = _sweep_command(scenario_file, store)
    command[command.index("--workers") + 1] = "2"
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120.0
    killed = None
    while time.monotonic() < deadline and process.poll() is None and killed is None:
        logs = store / LOGS_DIR
        workers = _pool_workers(process.pid)
        if logs.is_dir() and len(list(logs.glob("*.parquet"))) >= 2 and workers:
            killed = workers[0]
            os.kill(killed, signal.SIGKILL)  # as the OOM killer would
        time.sleep(0.05)
    assert killed is not None, "the sweep finished before a worker could be killed"
    out, err = process.communicate(timeout=300)
    assert process.returncode == 0, err[-2000:]
    assert "a worker died" in err
    assert "Traceback" not in err
    report = json.loads(out.strip().splitlines()[-1])
    assert (report["planned"], report["executed"], report["errors"]) == (12, 12, [])
    with ResultStore(store, read_only=True) as opened:
        keys = [run["key"] for run in opened.records()]
        assert len(keys) == len(set(keys)) == 12  # nothing lost, nothing twice
        assert not opened.orphan_logs()
        assert opened.lost_keys() == set()
