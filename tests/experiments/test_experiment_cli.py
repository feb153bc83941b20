"""``vlm-case experiment run|tables|figures`` and ``vlm-case reproduce`` end to end."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from vlm_case.analysis import reproduce as reproduce_module
from vlm_case.analysis.sections import write_section
from vlm_case.cli.main import main
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.runs import RunSpec, plan_runs, plan_user_scenarios
from vlm_case.experiments.store import ResultStore
from vlm_case.scenarios.catalogue import paper_spec
from vlm_case.scenarios.scenario_file import load_scenarios


def _last_json(capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    return data


def test_a_user_scenario_is_stored_like_a_paper_one(
    tmp_path: Path, scenario_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    store = tmp_path / "store"
    args = ["experiment", "run", "--scenarios", str(scenario_file), "--controllers"]
    args += ["case-mpc", "--seeds", "0", "--context", "oracle", "--store", str(store)]
    assert main([*args, "--json"]) == 0
    report = _last_json(capsys)
    assert report["executed"] == 2
    assert report["errors"] == []
    with ResultStore(store, read_only=True) as opened:
        records = {r["scenario_id"]: r for r in opened.records()}
        snowy = records["short-dry-then-snow"]
        log = opened.log(snowy["key"])
    assert snowy["group"] == "no_lead"
    assert snowy["condition"] == "N1"
    # The road turns to snow 60 m into the route: the wheels meet mu 0.2 there.
    start = snowy["route_start_s_m"]
    before = log["mu_true"][log["s_m"] < start + 59.0]
    after = log["mu_true"][log["s_m"] > start + 61.0]
    assert set(before.round(3)) == {0.8}
    assert after.size > 0
    assert set(after.round(3)) == {0.2}
    # A rerun of the same command finds both runs done.
    assert main([*args, "--json"]) == 0
    assert _last_json(capsys)["skipped"] == 2
    # Compared with itself the store differs nowhere; a missing store is named.
    assert main(["experiment", "compare", "--before", str(store), "--after", str(store)]) == 0
    assert "2 runs in both (0 only before, 0 only after); outcome changed in 0" in (
        capsys.readouterr().out
    )
    missing = tmp_path / "missing"
    assert main(["experiment", "compare", "--before", str(missing), "--after", str(store)]) == 2
    assert str(missing) in capsys.readouterr().err


def test_user_and_paper_runs_share_one_record_shape(
    scenario_file: Path, oracle_config: VlmCaseConfig
) -> None:
    from vlm_case.experiments.runs import RunRecord, execute_run

    user = plan_user_scenarios(
        load_scenarios(scenario_file)[:1], ("pure-pursuit",), (0,), oracle_config
    )
    paper = plan_runs([paper_spec("town03", "N1", 40.0)], ("pure-pursuit",), (0,), oracle_config)
    results = [execute_run(spec) for spec in (*user, *paper)]
    assert all(isinstance(r, RunRecord) for r in results)
    a, b = (r.summary for r in results if isinstance(r, RunRecord))
    assert a.keys() == b.keys()
    assert b["scenario_id"] == "town03-N1-40"
    assert b["outcome"] == "success"


def test_tables_and_figures_from_a_store(
    tmp_path: Path, oracle_config: VlmCaseConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlm_case.experiments.sweep import run_sweep

    specs = [paper_spec("town03", "C3", 40.0)]
    plan = plan_runs(specs, ("base-mpc", "case-mpc"), (0,), oracle_config)
    run_sweep(plan, tmp_path / "store", workers=1, progress=False)
    out = tmp_path / "tables"
    assert (
        main(
            [
                "experiment",
                "tables",
                "--store",
                str(tmp_path / "store"),
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    report = _last_json(capsys)
    assert report["tables"] == ["table2_lead_brake", "table5_ablation"]
    for suffix in ("", "_vs_paper"):
        for extension in ("csv", "md", "tex"):
            assert (out / f"table2_lead_brake{suffix}.{extension}").is_file()
    figures = tmp_path / "figures"
    assert (
        main(
            [
                "experiment",
                "figures",
                "--store",
                str(tmp_path / "store"),
                "--out",
                str(figures),
                "--json",
            ]
        )
        == 0
    )
    drawn = _last_json(capsys)
    assert (figures / "figure5_lead_brake_outcomes.png").is_file()
    assert (figures / "figure6_lead_brake_snow_trajectories.pdf").is_file()
    assert set(drawn["missing"]) == {"figure7", "figure8"}  # no such runs stored


def test_a_store_that_mixes_backends_must_be_told_which(
    tmp_path: Path, oracle_config: VlmCaseConfig, capsys: pytest.CaptureFixture[str]
) -> None:
    from dataclasses import replace

    from vlm_case.experiments.sweep import run_sweep

    spec = [paper_spec("town03", "N1", 40.0)]
    surrogate = replace(oracle_config, context=replace(oracle_config.context, backend="surrogate"))
    plan = plan_runs(spec, ("pure-pursuit",), (0,), oracle_config)
    plan += plan_runs(spec, ("pure-pursuit",), (0,), surrogate)
    run_sweep(plan, tmp_path / "store", workers=1, progress=False)
    args = [
        "experiment",
        "tables",
        "--store",
        str(tmp_path / "store"),
        "--out",
        str(tmp_path / "t"),
    ]
    assert main(args) == 2
    assert "choose one with --context" in capsys.readouterr().err
    assert main([*args, "--context", "oracle"]) == 0


def test_reproduce_writes_the_report_and_resumes(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    def tiny(config: VlmCaseConfig, *, quick: bool) -> list[RunSpec]:
        assert quick
        specs = [paper_spec("town03", "C3", 40.0)]
        return plan_runs(specs, ("fixed-envelope-mpc", "case-mpc"), (0,), config)

    monkeypatch.setattr(reproduce_module, "reproduce_runs", tiny)
    monkeypatch.setattr(reproduce_module, "QUICK_PERCEPTION_FRAMES", 8)
    out = tmp_path / "out"
    args = ["reproduce", "--quick", "--out", str(out), "--context", "oracle", "--json"]
    assert main(args) == 0
    first = _last_json(capsys)
    assert first["executed"] == 2
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    for heading in (
        "## Table 2: lead braking",
        "## Table 5: ablation",
        "## Table 1: context inference",
        "## Where we differ from the paper, and why",
        "## Where the run time goes",
        "## The paper's findings against our runs",
        "## Configuration",
    ):
        assert heading in report
    # The findings table counts our runs: the one CASE run, and no no-lead runs at all.
    assert "| VLM-CASE-MPC succeeds in every run of every group | 198/198 | 1/1 succeed |" in report
    assert "no runs in this report" in report
    assert "vlm-case classifier" in report  # Table 1 scored the embedded model
    assert (out / "tables" / "table1_context.tex").is_file()
    assert (out / "figures" / "figure5_lead_brake_outcomes.png").is_file()
    # A study's section (vlm-case study ... --report) outlives the report's rewrite.
    write_section(out / "REPORT.md", "perception", "## A study\n\nits findings")
    assert main(args) == 0
    again = _last_json(capsys)
    assert again["executed"] == 0
    assert again["skipped"] == 2
    rewritten = (out / "REPORT.md").read_text(encoding="utf-8")
    assert rewritten.count("<!-- study:perception -->") == 1
    assert "its findings" in rewritten


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--address", "auto"], "--address: only the ray executor"),
        (["--workers", "0"], "--workers: must be >= 1"),
        (["--seeds", "-1"], "seeds: must be an integer from 0 to 2**63 - 1"),
    ],
)
def test_bad_sweep_settings_touch_no_store(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], named: str
) -> None:
    store = tmp_path / "store"
    args = ["experiment", "run", "--group", "lead_brake", "--store", str(store), *extra]
    assert main(args) == 2
    assert named in capsys.readouterr().err
    assert not store.exists()
