"""``vlm-case reproduce``: every run behind the paper's Tables 2-5, the tables, the figures,
Table 1 for the embedded classifier, and ``REPORT.md``, into one folder.

    OUT/store/        the result store (a rerun resumes from it)
    OUT/tables/       Tables 1-5 as CSV, Markdown and LaTeX, alone and beside the paper
    OUT/figures/      Figures 5-8 as PNG and PDF
    OUT/perception/   the held-out frames Table 1 scores the classifier on
    OUT/REPORT.md     all of it, the comparison with the paper and why we differ

``quick`` is a representative subset (every condition of the lead-braking group and its
ablation, dry and snow without a lead, clear day and dark night behind a constant lead, each
town at its top speed, one seed, and 96 frames for Table 1), minutes instead of the full
sweep.
"""

from __future__ import annotations

import time
from pathlib import Path

from vlm_case.analysis.figures import write_figures
from vlm_case.analysis.perception_table import classifier_row, published_rows, write_table1
from vlm_case.analysis.report import ReproduceResult, write_report
from vlm_case.analysis.tables import write_tables
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.runs import RunSpec, plan_group, plan_runs
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import run_sweep
from vlm_case.scenarios.catalogue import paper_spec
from vlm_case.scenarios.paper import (
    GROUP_CONDITIONS,
    GROUP_CONTROLLERS,
    PAPER_SEEDS,
    TOWN_SPEEDS_KPH,
    Group,
)
from vlm_case.sim.scenario import ScenarioGroup
from vlm_case.validation import UnavailableError

FULL_PERCEPTION_FRAMES = 1056
QUICK_PERCEPTION_FRAMES = 96
QUICK_CONDITIONS: dict[Group, tuple[str, ...]] = {
    Group.NO_LEAD: ("N1", "N3"),
    Group.CONSTANT_LEAD: ("L1", "L5"),
    Group.LEAD_BRAKING: GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING],
    Group.ABLATION: GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING],
}


def reproduce_runs(config: VlmCaseConfig, *, quick: bool) -> list[RunSpec]:
    """The runs of Tables 2-5 (``quick``: the subset of the module docstring)."""
    if not quick:
        return plan_group(Group.ALL, None, PAPER_SEEDS, config)
    runs: list[RunSpec] = []
    for group, conditions in QUICK_CONDITIONS.items():
        specs = [
            paper_spec(town, condition, max(speeds))
            for condition in conditions
            for town, speeds in TOWN_SPEEDS_KPH.items()
        ]
        runs += plan_runs(specs, GROUP_CONTROLLERS[group], (0,), config)
    return runs


def reproduce(
    out: Path,
    config: VlmCaseConfig,
    *,
    quick: bool = False,
    executor: ExecutorKind = ExecutorKind.LOCAL,
    workers: int = 2,
    address: str | None = None,
    progress: bool | None = None,
    command: str = "vlm-case reproduce",
) -> ReproduceResult:
    """Run what the store lacks, then write the tables, figures and REPORT.md (see module)."""
    start = time.perf_counter()
    runs = reproduce_runs(config, quick=quick)
    sweep = run_sweep(
        runs, out / "store", executor=executor, workers=workers, address=address, progress=progress
    )
    keys = {spec.key for spec in runs}
    with ResultStore(out / "store", read_only=True) as store:
        records = store.records(keys)
        tables = write_tables(records, out / "tables")
        figures = write_figures(store, records, out / "figures", config.vehicle.width_m)
        history = store.sweeps()
    rows = published_rows()
    frames = QUICK_PERCEPTION_FRAMES if quick else FULL_PERCEPTION_FRAMES
    try:
        row = classifier_row(out / "perception", frames, config.context.classifier_weights, workers)
        rows.append(row)
        note = (
            f"{row.frames} held-out frames at 1280x720 (seed 7, the last 30 % of each route; the "
            "shipped model was trained on seed 0, the first 70 %)."
        )
    except UnavailableError as error:
        note = f"not scored: {error}"
    write_table1(rows, out / "tables")
    result = ReproduceResult(
        out=out,
        report=out / "REPORT.md",
        sweep=sweep,
        runs=len(keys),
        tables=tables,
        figures=figures,
        perception=rows,
        perception_note=note,
        wall_s=time.perf_counter() - start,
        history=history,
    )
    write_report(result, records, config, quick=quick, command=command)
    return result
