"""Running the friction-estimate study and writing its tables, figure and REPORT section."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.figures import pyplot, save_figure
from vlm_case.experiments.studies.friction import (
    BLACK_ICE_FRICTION,
    Arm,
    ArmResult,
    RunMeasures,
    measure_run,
    plan_study,
    summarise,
)
from vlm_case.experiments.studies.report_section import figure_links, formatted, write_study_outputs
from vlm_case.experiments.studies.stored import StudyResult, sweep_and_read
from vlm_case.loop.log_schema import RunLog

STUDY = "friction"
FrictionStudyResult = StudyResult[RunMeasures, ArmResult]
"""What the study wrote."""


def _result_lines(results: list[ArmResult]) -> list[str]:
    lines = [
        "| case | scenarios | context | success | outcomes | tyres overruled (runs) | "
        "first overruled after (m) | mean abs mu error | min clearance (m) | min TTC (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        m = r.means
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(r.outcomes.items()))
        lines.append(
            f"| {r.case} | {r.group} | {r.arm} | {r.successes}/{r.runs} | {outcomes} | "
            f"{r.overruled}/{r.runs} | {formatted(m['overruled_m'], 1)} | "
            f"{formatted(m['mu_error'], 2)} | {formatted(m['min_clearance_m'], 2)} | "
            f"{formatted(m['min_ttc_s'], 2)} |"
        )
    return lines


def _totals(results: list[ArmResult]) -> list[str]:
    lines = []
    for case in dict.fromkeys(r.case for r in results):
        for arm in dict.fromkeys(r.arm for r in results if r.case is case):
            chosen = [r for r in results if r.case is case and r.arm is arm]
            lines.append(
                f"- {case}, {arm}: {sum(r.successes for r in chosen)}/"
                f"{sum(r.runs for r in chosen)} runs succeed"
            )
    return lines


def section_markdown(
    results: list[ArmResult], seeds: Sequence[int], figures: list[Path], report_dir: Path
) -> str:
    """The study's REPORT section (figure links relative to ``report_dir``)."""
    runs = sum(r.runs for r in results)
    lines = [
        "## Beyond the paper: a friction estimate that checks the camera",
        "",
        "CASE-MPC with the friction estimate from the car's own dynamics "
        "(`context.friction_estimate`, off in the paper's runs; `vlm-case study friction`) "
        "against the same controller without it, where the context's mu is wrong. Snow read "
        "as dry: the surrogate reads every snowy road dry (the other fields exact, the "
        "paper's latency); the correct context is the oracle's. Black ice: a stretch of "
        f"friction {BLACK_ICE_FRICTION:g} that looks and reads dry (the oracle answers its "
        "label). 'Overruled' is where the loop's mu first fell below the context's on the "
        "slippery road, in metres into it; the mu error is the loop's mu against the true "
        f"one there. Seeds {', '.join(map(str, seeds))}, {runs} runs.",
        "",
        *_totals(results),
        "",
        *_result_lines(results),
        "",
    ]
    return "\n".join(lines + figure_links(figures, report_dir))


def write_figures(
    measures: list[RunMeasures], logs: dict[str, RunLog], directory: Path
) -> list[Path]:
    """For one run of each case with the estimate (the first seed): the true mu, the
    context's, the estimate with its bounds and the loop's, along the course."""
    plt = pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    examples: dict[str, RunMeasures] = {}
    for m in measures:
        if m.planned.arm is Arm.WRONG_WITH_ESTIMATE and m.planned.run.key in logs:
            examples.setdefault(str(m.planned.case), m)
    if not examples:
        return []
    figure, axes = plt.subplots(1, len(examples), figsize=(5.0 * len(examples), 3.2))
    for axis, (case, m) in zip(np.atleast_1d(axes), examples.items(), strict=True):
        log = logs[m.planned.run.key]
        s = np.asarray(log["s_m"], dtype=float)
        axis.plot(s, log["mu_true"], color="black", label="true mu")
        axis.plot(s, log["mu_context"], color="#2166ac", linestyle="--", label="context's mu")
        axis.fill_between(
            s, log["mu_estimate_low"], log["mu_estimate_high"], color="#b2182b", alpha=0.2
        )
        axis.plot(s, log["mu_estimate"], color="#b2182b", linewidth=0.8, label="estimate")
        axis.plot(s, log["mu_loop"], color="#1b7837", label="loop's mu")
        axis.set_title(f"{case}: {m.planned.run.scenario.scenario_id}", fontsize=9)
        axis.set_xlabel("course arc length (m)")
        axis.set_ylim(0.0, 1.25)
        axis.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("friction coefficient")
    np.atleast_1d(axes)[0].legend(fontsize=6, loc="upper right")
    figure.tight_layout()
    return save_figure(figure, directory, "friction_estimate")


def run_friction_study(
    out: Path,
    config: VlmCaseConfig,
    *,
    seeds: tuple[int, ...] = (0, 1, 2),
    quick: bool = False,
    executor: ExecutorKind = ExecutorKind.LOCAL,
    workers: int = 1,
    address: str | None = None,
    progress: bool | None = None,
    report: Path | None = None,
) -> FrictionStudyResult:
    """Sweep the study into ``out/store``; write its CSVs, figure and REPORT section."""
    start = time.perf_counter()
    planned = plan_study(config, seeds, quick=quick)
    out.mkdir(parents=True, exist_ok=True)
    stored = sweep_and_read(
        [item.run for item in planned],
        out / "store",
        executor=executor,
        workers=workers,
        address=address,
        progress=progress,
    )
    measures = [
        measure_run(item, stored.records[item.run.key], stored.logs[item.run.key])
        for item in planned
        if item.run.key in stored.records
    ]
    results = summarise(measures)
    figures = write_figures(measures, stored.logs, out / "figures")
    files = write_study_outputs(
        out,
        STUDY,
        {
            "friction_runs.csv": [m.row() for m in measures],
            "friction_study.csv": [r.row() for r in results],
        },
        figures,
        lambda report_dir: section_markdown(results, seeds, figures, report_dir),
        report,
        len(planned) - len(measures),
    )
    return FrictionStudyResult(
        out=out,
        runs=len(planned),
        sweep=stored.sweep,
        measures=measures,
        results=results,
        files=files,
        wall_s=time.perf_counter() - start,
    )
