"""``REPORT.md`` of a reproduction: what ran, the paper's findings and tables beside ours, the
figures, a section per disagreement saying what our runs show and which difference of the
physics bears on it (:mod:`.findings`), the configuration, and the studies' sections.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vlm_case import __version__
from vlm_case.analysis.findings import claims_section, disagreement_sections
from vlm_case.analysis.perception_table import PerceptionRow, table1_markdown
from vlm_case.analysis.sections import study_sections
from vlm_case.analysis.tables import MARK, Table, to_markdown
from vlm_case.config import VlmCaseConfig, dump_config
from vlm_case.experiments.sweep import SweepSummary
from vlm_case.scenarios.paper import CONTROLLER_LABELS
from vlm_case.sim.scenario import ScenarioGroup


@dataclass(frozen=True)
class ReproduceResult:
    """What ``reproduce`` wrote and measured."""

    out: Path
    report: Path
    sweep: SweepSummary
    runs: int
    tables: list[Table]
    figures: dict[str, list[Path]]
    perception: list[PerceptionRow]
    perception_note: str
    wall_s: float
    history: list[dict[str, Any]]


def timing_summary(records: list[dict[str, Any]]) -> dict[str, float]:
    """Where the runs' wall time went, summed over runs (seconds)."""
    keys = ("wall_s", "compose_s", "drive_s", "controller_s", "encode_s")
    return {key: sum(float(r["timings"].get(key, 0.0)) for r in records) for key in keys}


def _git(here: Path, *arguments: str) -> str:
    """What a git command prints in the checkout that holds ``here`` (raises if it fails)."""
    return subprocess.run(
        ["git", "-C", str(here), *arguments],
        capture_output=True,
        text=True,
        timeout=10,
        check=True,
    ).stdout.strip()


def _code_version() -> str:
    """The package version and, in a git checkout, the commit (with ``+dirty``)."""
    here = Path(__file__).resolve().parent
    try:
        commit = _git(here, "rev-parse", "--short", "HEAD")
        dirty = _git(here, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return f"vlm-case {__version__}"
    return f"vlm-case {__version__}, git {commit}{'+dirty' if dirty else ''}"


def _success_overview(records: list[dict[str, Any]]) -> str:
    order = list(CONTROLLER_LABELS)
    counts: dict[tuple[str, str], list[int]] = {}
    for record in records:
        tally = counts.setdefault((str(record["group"]), str(record["controller"])), [0, 0])
        tally[0] += record["outcome"] == "success"
        tally[1] += 1
    lines = ["| Group | Controller | Runs | Success (%) |", "| --- | --- | ---: | ---: |"]
    # The report's order: the paper's main result (lead braking) first.
    groups = [
        ScenarioGroup.LEAD_BRAKING.value,
        ScenarioGroup.NO_LEAD.value,
        ScenarioGroup.CONSTANT_LEAD.value,
    ]
    for (group, controller), (successes, runs) in sorted(
        counts.items(),
        key=lambda item: (
            groups.index(item[0][0]) if item[0][0] in groups else len(groups),
            order.index(item[0][1]) if item[0][1] in order else len(order),
        ),
    ):
        name = CONTROLLER_LABELS.get(controller, controller)
        lines.append(f"| {group} | {name} | {runs} | {100.0 * successes / runs:.1f} |")
    return "\n".join(lines)


def _history(sweeps: list[dict[str, Any]]) -> str:
    lines = [
        "| Finished (UTC) | Planned | Already stored | Ran | Errors | Wall (s) | Run time (s) "
        "| Executor | Workers | Machine |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | --- |",
    ]
    for sweep in sweeps:
        lines.append(
            f"| {sweep['finished_at']:%Y-%m-%d %H:%M} | {sweep['planned']} | {sweep['skipped']} "
            f"| {sweep['executed']} | {sweep['errors']} | {sweep['wall_s']:.1f} "
            f"| {sweep['run_wall_s']:.1f} | {sweep['executor']} | {sweep['workers']} "
            f"| {sweep['machine']} |"
        )
    return "\n".join(lines) + "\n"


def _header(
    result: ReproduceResult, config: VlmCaseConfig, *, quick: bool, command: str
) -> list[str]:
    """What ran, on what, and how long it took (and, for the quick subset, what it is not)."""
    sweep = result.sweep
    mode = "quick (a representative subset)" if quick else "full (every run behind Tables 2-5)"
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    lines = [
        "# vlm-case: the VLM-CASE paper's closed-loop evidence, reproduced",
        "",
        f"- Mode: {mode}",
        f"- Command: `{command}`",
        f"- Code: {_code_version()}; written {now}",
        f"- Machine: {platform.platform()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}",
        f"- Context backend: {config.context.backend} (safeguard "
        f"{'on' if config.context.safeguard.enabled else 'off'}); MPC solver "
        f"{config.controller.mpc.solver}",
        f"- Runs: {result.runs} planned; {sweep.executed} run by this invocation, "
        f"{sweep.skipped} already in the store; {len(sweep.errors)} raised an error",
        f"- This invocation took {result.wall_s:.1f} s ({sweep.wall_s:.1f} s sweeping, "
        f"{sweep.run_wall_s:.1f} s of run time over its workers).",
        "",
    ]
    if quick:
        lines += [
            "The quick subset drives each town at its top speed with one seed, while the "
            "paper averages over every speed and three seeds: aggregates such as mean "
            "speed and mean gap are not comparable with the paper's in this mode, and a "
            "success rate over two runs moves in steps of 50 %.",
            "",
        ]
    return lines


def _timing_section(records: list[dict[str, Any]]) -> list[str]:
    """Where the stored runs' wall time went."""
    timing = timing_summary(records)
    total = timing["wall_s"] or 1.0
    share = {key: 100.0 * value / total for key, value in timing.items()}
    return [
        "## Where the run time goes",
        "",
        f"Over the {len(records)} stored runs of this report, {timing['wall_s']:.1f} s of run "
        f"time: composing {share['compose_s']:.1f} % (the first run of a solver in a worker "
        f"loads it), driving {share['drive_s']:.1f} % (of which the controller's decisions "
        f"{share['controller_s']:.1f} %, the rest the plant, the context and the loop), "
        f"encoding the log {share['encode_s']:.1f} %.",
        "",
    ]


def _table_sections(result: ReproduceResult) -> list[str]:
    """Tables 2-5 beside the paper, then Table 1."""
    lines: list[str] = []
    for table in result.tables:
        lines += [
            f"## {table.spec.title}",
            "",
            f"{table.differences} cell(s) differ from the paper ({MARK}).",
            "",
            to_markdown(table, beside=True),
        ]
    return [
        *lines,
        "## Table 1: context inference",
        "",
        f"The embedded classifier: {result.perception_note}",
        "",
        table1_markdown(result.perception),
    ]


def _figure_section(result: ReproduceResult) -> list[str]:
    """Each figure's PNGs, linked relative to the report (or why it is missing)."""
    lines = ["## Figures", ""]
    for name, paths in result.figures.items():
        pngs = [p for p in paths if p.suffix == ".png"]
        if not pngs:
            lines.append(f"- {name}: no runs for it in this report.")
        for png in pngs:
            lines.append(f"![{png.stem}]({png.relative_to(result.out).as_posix()})")
    return [*lines, ""]


def write_report(
    result: ReproduceResult,
    records: list[dict[str, Any]],
    config: VlmCaseConfig,
    *,
    quick: bool,
    command: str,
) -> Path:
    """Write ``REPORT.md`` (see module docstring): what ran, the sweeps, the run time, the
    paper's findings and the tables beside ours, the figures, the disagreements and their
    reasons, the configuration, and the studies' sections the old report held."""
    lines = [
        *_header(result, config, quick=quick, command=command),
        "## The sweeps that wrote the store",
        "",
        _history(result.history),
        *_timing_section(records),
        "## The paper's findings against our runs",
        "",
        claims_section(records),
        "## Success by group and controller",
        "",
        _success_overview(records),
        "",
        *_table_sections(result),
        *_figure_section(result),
        "## Where we differ from the paper, and why",
        "",
        disagreement_sections(result.tables, records),
        "## Configuration",
        "",
        "Every run used this resolved configuration, with its own `controller.name`:",
        "",
        "```yaml",
        dump_config(config).rstrip(),
        "```",
        "",
    ]
    # The studies' sections (``vlm-case study ... --report``) outlive a rewrite.
    for section in study_sections(result.report):
        lines += [section, ""]
    result.report.write_text("\n".join(lines), encoding="utf-8")
    return result.report
