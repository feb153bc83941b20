"""Running the surface-transition study and writing its tables, figures and REPORT section."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.figures import pyplot, save_figure
from vlm_case.experiments.studies.report_section import figure_links, formatted, write_study_outputs
from vlm_case.experiments.studies.stored import StudyResult, sweep_and_read
from vlm_case.experiments.studies.transitions import (
    VIEW_RANGE_M,
    Arm,
    CaseResult,
    Direction,
    RunMeasures,
    first_curve,
    measure_run,
    plan_study,
    summarise,
)
from vlm_case.loop.log_schema import RunLog
from vlm_case.sim.route import load_route

STUDY = "transitions"
TransitionStudyResult = StudyResult[RunMeasures, CaseResult]
"""What the study wrote."""
ARM_COLOURS = {
    Arm.CAMERA: "#1b7837",
    Arm.VIEW_ORACLE: "#762a83",
    Arm.ORACLE: "#2166ac",
    Arm.WHEELS: "#b2182b",
}


def _case_lines(results: list[CaseResult]) -> list[str]:
    lines = [
        "| town | change | before curve | context | success | within limit | speed at change "
        "| at curve entry | at sharpest | curve limit | max speed / limit | context switch "
        "from change (m) | min clearance (m) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        t, m = r.transition, r.means
        lines.append(
            f"| {t.town} | {t.direction.value.replace('_', ' ')} | {t.distance_m:g} m | "
            f"{r.arm} | {r.successes}/{r.runs} | {r.within_limit}/{r.runs} | "
            f"{formatted(m['speed_at_change_kph'], 1)} | "
            f"{formatted(m['speed_at_curve_kph'], 1)} | {formatted(m['speed_at_peak_kph'], 1)} | "
            f"{formatted(m['curve_limit_kph'], 1)} | {formatted(m['peak_speed_ratio'], 2)} | "
            f"{formatted(m['switch_m'], 1)} | {formatted(m['min_clearance_m'], 2)} |"
        )
    return lines


def _findings(results: list[CaseResult]) -> list[str]:
    """One line per (town, direction, arm), over all distances and seeds."""
    lines = []
    keys = dict.fromkeys((r.transition.town, r.transition.direction, r.arm) for r in results)
    for town, direction, arm in keys:
        chosen = [
            r
            for r in results
            if (r.transition.town, r.transition.direction, r.arm) == (town, direction, arm)
        ]
        runs = sum(r.runs for r in chosen)
        lines.append(
            f"- {town}, {direction.value.replace('_', ' ')}, {arm}: "
            f"{sum(r.successes for r in chosen)}/{runs} runs succeed, "
            f"{sum(r.within_limit for r in chosen)}/{runs} stay within the friction-limited "
            "speed through the curve"
        )
    return lines


def section_markdown(
    results: list[CaseResult], seeds: Sequence[int], figures: list[Path], report_dir: Path
) -> str:
    """The study's REPORT section (figure links relative to ``report_dir``)."""
    runs = sum(r.runs for r in results)
    lines = [
        "## Beyond the paper: does the car slow before the snow?",
        "",
        "CASE-MPC on each town's curve with the road changing surface before it "
        "(`vlm-case study transitions`); the camera renders the new surface where it begins. "
        "Contexts: `camera` = the embedded classifier on the rendered frames every 2 s; "
        f"`view-oracle` = the least-grip surface within {VIEW_RANGE_M:g} m ahead, exact, every "
        "2 s; `oracle` = the surface under the wheels, exact, every 2 s; `wheels` = the "
        "surface under the wheels at every control step (20 Hz). Speeds in km/h, means over "
        f"seeds {', '.join(map(str, seeds))} ({runs} runs); the curve limit is "
        "sqrt(mu g / |kappa|) at the curve's sharpest point on its true surface; the context "
        "switch is where the context in force first held the new surface, from the change "
        "(negative: before the wheels reached it); 'within limit' counts the runs whose speed "
        "stayed at or below the local friction-limited speed all through the curve.",
        "",
        *_findings(results),
        "",
        *_case_lines(results),
        "",
    ]
    return "\n".join(lines + figure_links(figures, report_dir))


def write_figures(
    measures: list[RunMeasures], logs: dict[str, RunLog], directory: Path
) -> list[Path]:
    """Speed against the distance to the curve (dry to snow, the first seed, one panel per
    town and distance), each arm a line, with the change and the curve's limit marked."""
    plt = pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    chosen = [
        m
        for m in measures
        if m.planned.transition.direction is Direction.DRY_TO_SNOW
        and m.planned.run.key in logs
        and m.planned.run.seed == min(x.planned.run.seed for x in measures)
    ]
    panels = sorted(
        {(m.planned.transition.town, m.planned.transition.distance_m) for m in chosen},
        key=lambda p: (p[0], -p[1]),
    )
    if not panels:
        return []
    towns = sorted({town for town, _ in panels})
    columns = max(sum(1 for t, _ in panels if t == town) for town in towns)
    figure, axes = plt.subplots(
        len(towns), columns, figsize=(3.6 * columns, 3.0 * len(towns)), squeeze=False
    )
    for row, town in enumerate(towns):
        route = load_route(town)
        curve = first_curve(route)
        town_panels = [p for p in panels if p[0] == town]
        for column, (_, distance) in enumerate(town_panels):
            axis = axes[row][column]
            for m in chosen:
                t = m.planned.transition
                if (t.town, t.distance_m) != (town, distance):
                    continue
                log = logs[m.planned.run.key]
                s = np.asarray(log["s_m"], dtype=float) - curve.start_s_m
                keep = (s > -160.0) & (s < curve.end_s_m - curve.start_s_m + 30.0)
                axis.plot(
                    s[keep],
                    3.6 * np.asarray(log["speed_mps"], dtype=float)[keep],
                    color=ARM_COLOURS[m.planned.arm],
                    label=str(m.planned.arm),
                )
            limit = next(m.curve_limit_kph for m in chosen if m.planned.transition.town == town)
            axis.axvline(-distance, color="grey", linestyle=":", label="snow begins")
            axis.axvline(0.0, color="black", linewidth=0.8, label="curve entry")
            axis.axhline(limit, color="black", linestyle="--", linewidth=0.8, label="curve limit")
            axis.set_title(f"{town}, snow {distance:g} m before the curve", fontsize=9)
            axis.set_xlabel("distance past the curve's entry (m)")
            axis.grid(alpha=0.3)
        for column in range(len(town_panels), columns):
            axes[row][column].axis("off")
        axes[row][0].set_ylabel("speed (km/h)")
    axes[0][0].legend(fontsize=6, loc="lower left")
    figure.tight_layout()
    return save_figure(figure, directory, "transitions_speed")


def run_transition_study(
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
) -> TransitionStudyResult:
    """Sweep the study into ``out/store``; write its CSVs, figure and REPORT section.

    Args:
        out: the study's folder (``store/``, ``transitions_runs.csv``,
            ``transitions_study.csv``, ``figures/``).
        report: the REPORT.md to put the section in (default ``out/REPORT.md``).
    """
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
    routes = {name: load_route(name) for name in {p.transition.town for p in planned}}
    measures = [
        measure_run(
            item,
            stored.records[item.run.key],
            stored.logs[item.run.key],
            routes[item.transition.town],
        )
        for item in planned
        if item.run.key in stored.records
    ]
    results = summarise(measures)
    figures = write_figures(measures, stored.logs, out / "figures")
    files = write_study_outputs(
        out,
        STUDY,
        {
            "transitions_runs.csv": [m.row() for m in measures],
            "transitions_study.csv": [r.row() for r in results],
        },
        figures,
        lambda report_dir: section_markdown(results, seeds, figures, report_dir),
        report,
        len(planned) - len(measures),
    )
    return TransitionStudyResult(
        out=out,
        runs=len(planned),
        sweep=stored.sweep,
        measures=measures,
        results=results,
        files=files,
        wall_s=time.perf_counter() - start,
    )
