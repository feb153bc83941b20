"""Running the perception-error study and writing its table, figures and REPORT section."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.figures import pyplot, save_figure
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.studies.perception import (
    CellResult,
    Tolerance,
    analyse,
    plan_study,
    tolerances,
)
from vlm_case.experiments.studies.report_section import figure_links, write_study_outputs
from vlm_case.experiments.sweep import SweepSummary, run_sweep

STUDY = "perception"
MODE_COLOURS = {"uniform": "#2166ac", "snow_as_dry": "#b2182b", "fog_as_clear": "#762a83"}
MODE_LABELS = {
    "uniform": "uniform errors",
    "snow_as_dry": "surface read as dry",
    "fog_as_clear": "weather read as clear",
}


@dataclass(frozen=True)
class PerceptionStudyResult:
    """What the study wrote."""

    out: Path
    runs: int
    sweep: SweepSummary
    results: list[CellResult]
    tolerances: list[Tolerance]
    files: list[Path]
    wall_s: float


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:g} %"


def _tolerance_lines(found: list[Tolerance]) -> list[str]:
    lines = [
        "| error mode | scenario set | safeguard | no failure down to | first failure at |",
        "| --- | --- | --- | --- | --- |",
    ]
    for item in found:
        lines.append(
            f"| {MODE_LABELS[str(item.mode)]} | {item.scenario_set} | "
            f"{'on' if item.safeguard else 'off'} | {_percent(item.holds_to)} | "
            f"{_percent(item.first_failure) if item.first_failure is not None else 'none'} |"
        )
    return lines


def _cell_lines(results: list[CellResult], sweep: str) -> list[str]:
    chosen = sorted(
        (r for r in results if r.cell.sweep == sweep),
        key=lambda r: (
            r.scenario_set,
            str(r.cell.mode),
            r.cell.safeguard,
            -r.cell.accuracy if sweep == "accuracy" else r.cell.latency_s,
        ),
    )
    varied = "accuracy" if sweep == "accuracy" else "latency (s)"
    lines = [
        f"| scenario set | error mode | safeguard | {varied} | runs | success (95 % CI) | "
        "failures/km | mean min TTC (s) | outcomes |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in chosen:
        low, high = r.success_ci
        value = f"{100 * r.cell.accuracy:g} %" if sweep == "accuracy" else f"{r.cell.latency_s:g}"
        ttc = "-" if math.isnan(r.min_ttc_s) else f"{r.min_ttc_s:.2f}"
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(r.outcomes.items()))
        lines.append(
            f"| {r.scenario_set} | {MODE_LABELS[str(r.cell.mode)]} | "
            f"{'on' if r.cell.safeguard else 'off'} | {value} | {r.runs} | "
            f"{r.success_pct:.0f} % ({100 * low:.0f}-{100 * high:.0f}) | "
            f"{r.failures_per_km:.3f} | {ttc} | {outcomes} |"
        )
    return lines


def section_markdown(
    results: list[CellResult],
    found: list[Tolerance],
    seeds: Sequence[int],
    figures: list[Path],
    report_dir: Path,
) -> str:
    """The study's REPORT section (figure links relative to ``report_dir``)."""
    runs = sum(r.runs for r in results)
    lines = [
        "## Beyond the paper: how wrong may perception be?",
        "",
        "CASE-MPC with the surrogate VLM in the loop (`vlm-case study perception`): its error "
        "rate and latency are settings, its errors either uniform over the other labels or "
        "directed at the dangerous one. Accuracy sweep at the paper's latency (1.24 s +- 0.1); "
        "latency sweep at 90 % uniform accuracy on snow. Safeguard off: every validated "
        "answer applies at once; on: a relaxing reading needs two agreeing answers. Success "
        f"intervals are 95 % Wilson intervals over each cell's runs (scenarios x seeds "
        f"{', '.join(map(str, seeds))}); {runs} runs in all (a run shared by two scenario sets "
        "counts in both).",
        "",
        "### Where failures begin",
        "",
        *_tolerance_lines(found),
        "",
        "### Accuracy sweep",
        "",
        *_cell_lines(results, "accuracy"),
        "",
        "### Latency sweep",
        "",
        *_cell_lines(results, "latency"),
        "",
    ]
    return "\n".join(lines + figure_links(figures, report_dir))


def _series(
    results: list[CellResult], sweep: str, name: str
) -> dict[tuple[str, bool], list[CellResult]]:
    series: dict[tuple[str, bool], list[CellResult]] = {}
    for r in results:
        if r.cell.sweep == sweep and r.scenario_set == name:
            series.setdefault((str(r.cell.mode), r.cell.safeguard), []).append(r)
    return series


def write_figures(results: list[CellResult], directory: Path) -> list[Path]:
    """Success rate against accuracy and against latency, a panel per scenario set, with
    the Wilson intervals as error bars."""
    plt = pyplot()
    directory.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for sweep, x_label in (
        ("accuracy", "accuracy of the misread field(s) (%)"),
        ("latency", "latency (s)"),
    ):
        names = sorted({r.scenario_set for r in results if r.cell.sweep == sweep})
        if not names:
            continue
        figure, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4), squeeze=False)
        for axis, name in zip(axes[0], names, strict=True):
            baseline = {
                r.cell.safeguard: r
                for r in results
                if sweep == "accuracy" and r.cell.accuracy == 1.0 and r.scenario_set == name
            }
            for (mode, safeguard), cells in sorted(_series(results, sweep, name).items()):
                if (
                    sweep == "accuracy"
                    and mode == "uniform"
                    and all(c.cell.accuracy == 1.0 for c in cells)
                ):
                    continue  # the baseline alone; drawn with each mode below
                points = list(cells)
                if (
                    sweep == "accuracy"
                    and safeguard in baseline
                    and baseline[safeguard] not in points
                ):
                    points.append(baseline[safeguard])
                points.sort(
                    key=lambda c: c.cell.accuracy if sweep == "accuracy" else c.cell.latency_s
                )
                xs = [
                    100 * c.cell.accuracy if sweep == "accuracy" else c.cell.latency_s
                    for c in points
                ]
                ys = [c.success_pct for c in points]
                # Clipped at 0: the interval's bounds carry rounding at 0 % and 100 %.
                low = [max(0.0, c.success_pct - 100 * c.success_ci[0]) for c in points]
                high = [max(0.0, 100 * c.success_ci[1] - c.success_pct) for c in points]
                axis.errorbar(
                    xs,
                    ys,
                    yerr=[low, high],
                    color=MODE_COLOURS[mode],
                    marker="o" if safeguard else "s",
                    linestyle="-" if safeguard else "--",
                    alpha=0.9,
                    capsize=3,
                    label=f"{MODE_LABELS[mode]}, safeguard {'on' if safeguard else 'off'}",
                )
            axis.set_title(name, fontsize=9)
            axis.set_xlabel(x_label)
            axis.set_ylim(-5, 105)
            axis.grid(alpha=0.3)
            if sweep == "accuracy":
                axis.invert_xaxis()
            axis.legend(fontsize=6, loc="lower left")
        axes[0][0].set_ylabel("success (%)")
        figure.tight_layout()
        paths += save_figure(figure, directory, f"perception_{sweep}")
    return paths


def run_perception_study(
    out: Path,
    config: VlmCaseConfig,
    *,
    seeds: tuple[int, ...] = (0,),
    quick: bool = False,
    executor: ExecutorKind = ExecutorKind.LOCAL,
    workers: int = 1,
    address: str | None = None,
    progress: bool | None = None,
    report: Path | None = None,
) -> PerceptionStudyResult:
    """Sweep the study into ``out/store`` and write its CSV, figures and REPORT section.

    Args:
        out: the study's folder (``store/``, ``perception_study.csv``, ``figures/``).
        report: the REPORT.md to put the section in (default ``out/REPORT.md``).
    """
    start = time.perf_counter()
    planned = plan_study(config, seeds, quick=quick)
    out.mkdir(parents=True, exist_ok=True)
    store_path = out / "store"
    summary = run_sweep(
        [item.run for item in planned],
        store_path,
        executor=executor,
        workers=workers,
        address=address,
        progress=progress,
    )
    with ResultStore(store_path, read_only=True) as store:
        records = store.records({item.run.key for item in planned})
    stored = {record["key"] for record in records}
    complete = [item for item in planned if item.run.key in stored]
    results = analyse(complete, records)
    found = tolerances(results)
    figures = write_figures(results, out / "figures")
    files = write_study_outputs(
        out,
        STUDY,
        {"perception_study.csv": [r.row() for r in results]},
        figures,
        lambda report_dir: section_markdown(results, found, seeds, figures, report_dir),
        report,
        len(planned) - len(complete),
    )
    return PerceptionStudyResult(
        out=out,
        runs=len({item.run.key for item in planned}),
        sweep=summary,
        results=results,
        tolerances=found,
        files=files,
        wall_s=time.perf_counter() - start,
    )
