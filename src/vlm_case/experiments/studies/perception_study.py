"""The perception-error study (:class:`~.protocol.Study`): its plan and measures from
:mod:`.perception`, its table, figures and REPORT section here."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from vlm_case.analysis.plotting import pyplot, save_figure
from vlm_case.analysis.sections import markdown_table
from vlm_case.experiments.studies.perception import (
    CellResult,
    PerceptionFindings,
    Tolerance,
    measure_run,
    plan_study,
    summarise_runs,
)
from vlm_case.experiments.studies.protocol import StudyData

NEEDS_LOGS = False  # the records alone


plan = plan_study


measure = measure_run
summarise = summarise_runs


MODE_COLOURS = {"uniform": "#2166ac", "snow_as_dry": "#b2182b", "fog_as_clear": "#762a83"}
MODE_LABELS = {
    "uniform": "uniform errors",
    "snow_as_dry": "surface read as dry",
    "fog_as_clear": "weather read as clear",
}


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:g} %"


def _tolerance_lines(found: list[Tolerance]) -> list[str]:
    headers = ("error mode", "scenario set", "safeguard", "no failure down to", "first failure at")
    rows = (
        (
            MODE_LABELS[str(item.mode)],
            item.scenario_set,
            "on" if item.safeguard else "off",
            _percent(item.holds_to),
            _percent(item.first_failure) if item.first_failure is not None else "none",
        )
        for item in found
    )
    return markdown_table(headers, rows)


def _cell_row(r: CellResult, sweep: str) -> tuple[object, ...]:
    low, high = r.success_ci
    value = f"{100 * r.cell.accuracy:g} %" if sweep == "accuracy" else f"{r.cell.latency_s:g}"
    return (
        r.scenario_set,
        MODE_LABELS[str(r.cell.mode)],
        "on" if r.cell.safeguard else "off",
        value,
        r.runs,
        f"{r.success_pct:.0f} % ({100 * low:.0f}-{100 * high:.0f})",
        f"{r.failures_per_km:.3f}",
        "-" if math.isnan(r.min_ttc_s) else f"{r.min_ttc_s:.2f}",
        ", ".join(f"{k} {v}" for k, v in sorted(r.outcomes.items())),
    )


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
    headers = (
        "scenario set",
        "error mode",
        "safeguard",
        varied,
        "runs",
        "success (95 % CI)",
        "failures/km",
        "mean min TTC (s)",
        "outcomes",
    )
    return markdown_table(headers, (_cell_row(r, sweep) for r in chosen))


TITLE = "Beyond the paper: how wrong may perception be?"
INTRO = """
CASE-MPC with the surrogate VLM in the loop (`vlm-case study perception`): its error rate and
latency are settings, its errors either uniform over the other labels or directed at the
dangerous one. Accuracy sweep at the paper's latency (1.24 s +- 0.1); latency sweep at 90 %
uniform accuracy on snow. Safeguard off: every validated answer applies at once; on: a relaxing
reading needs two agreeing answers. Success intervals are 95 % Wilson intervals over each
cell's runs (scenarios x seeds {seeds}); {runs} runs in all (a run shared by two scenario sets
counts in both).
"""
"""The section's opening paragraph (a template of the seeds and runs)."""


def section_blocks(results: list[CellResult], found: list[Tolerance]) -> list[list[str]]:
    """The section's sub-sections: where failures begin, the accuracy and latency sweeps."""
    return [
        ["### Where failures begin", "", *_tolerance_lines(found)],
        ["### Accuracy sweep", "", *_cell_lines(results, "accuracy")],
        ["### Latency sweep", "", *_cell_lines(results, "latency")],
    ]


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


def tables(data: StudyData) -> dict[str, list[dict[str, Any]]]:
    """The study's CSV: a row per (cell, scenario set)."""
    return {"perception_study.csv": [r.row() for r in data.findings.cells]}


def figures(data: StudyData, directory: Path) -> list[Path]:
    """Success against accuracy and against latency (:func:`write_figures`)."""
    return write_figures(data.findings.cells, directory)


def blocks(findings: PerceptionFindings) -> list[list[str]]:
    """The section's sub-sections (:func:`section_blocks`)."""
    return section_blocks(findings.cells, findings.tolerances)


def cli_lines(findings: PerceptionFindings) -> list[str]:
    """Where failures begin, a line per error mode, scenario set and safeguard."""
    return [
        f"{t.mode}, {t.scenario_set}, safeguard {'on' if t.safeguard else 'off'}: no "
        f"failure down to {'-' if t.holds_to is None else f'{100 * t.holds_to:g} %'}"
        for t in findings.tolerances
    ]


def cli_cases(findings: PerceptionFindings) -> tuple[str, list[dict[str, Any]]]:
    """The tolerances as plain data."""
    return "tolerances", [
        {
            "error_mode": str(t.mode),
            "scenario_set": t.scenario_set,
            "safeguard": t.safeguard,
            "holds_to": t.holds_to,
            "first_failure": t.first_failure,
        }
        for t in findings.tolerances
    ]
