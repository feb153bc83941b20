"""One protocol for every study, and the one runner that carries it out.

A study is a module with the members of :class:`Study`: how to plan its runs from a
configuration, what to measure on each stored run, how to summarise the measures into its
findings, and how to show them (CSV tables, figures, a REPORT section, the command line's
summary); a :class:`StudySpec` gives it its name and help. The runner
(:func:`run_study`) does the rest the same way for every study:

1. plan the runs (each planned item carries its :class:`~vlm_case.experiments.runs.RunSpec`);
2. sweep what the study's store lacks (a rerun resumes), then read the records back (and the
   per-step logs, for a study that measures them);
3. measure every stored run and summarise the measures;
4. write the CSV tables, the figures and the REPORT section (between the study's markers,
   which ``vlm-case reproduce`` keeps).

A new study is one module that provides these members, and one :class:`StudySpec` in
:mod:`vlm_case.experiments.studies.registry`, which the command line reads.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from vlm_case.analysis.sections import figure_links, study_section, write_study_outputs
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import ExecutorKind
from vlm_case.experiments.runs import RunSpec
from vlm_case.experiments.studies.stored import sweep_and_read
from vlm_case.experiments.sweep import SweepSummary
from vlm_case.loop.log_schema import RunLog


class Planned(Protocol):
    """A planned run of a study: its run, and whatever the study groups it by."""

    @property
    def run(self) -> RunSpec: ...


@dataclass(frozen=True)
class StudyData:
    """What a study's tables and figures are drawn from.

    Attributes:
        measures: each stored run's measures, in the plan's order.
        findings: their summary.
        logs: the stored runs' per-step logs by key (empty for a study that reads none).
    """

    measures: list[Any]
    findings: Any
    logs: dict[str, RunLog]


class Study(Protocol):
    """A study: a module with these members (see the module docstring).

    Its constants: ``NEEDS_LOGS`` (whether :meth:`measure` reads the per-step logs; else they
    stay unread), ``TITLE`` (its REPORT section's heading) and ``INTRO`` (the section's
    opening paragraph, a template of ``{seeds}`` and ``{runs}``, the measured runs).
    """

    NEEDS_LOGS: bool
    TITLE: str
    INTRO: str

    def plan(self, config: VlmCaseConfig, seeds: tuple[int, ...], quick: bool) -> Sequence[Planned]:
        """Every run of the study (each item has its ``run``) for a configuration and seeds;
        ``quick`` its small form."""

    def measure(self, item: Any, record: dict[str, Any], log: RunLog) -> Any:
        """What one stored run shows (``log`` is empty unless ``NEEDS_LOGS``)."""

    def summarise(self, measures: list[Any]) -> Any:
        """The findings from every measured run."""

    def tables(self, data: StudyData) -> dict[str, list[dict[str, Any]]]:
        """The CSV files to write: file name -> rows."""

    def figures(self, data: StudyData, directory: Path) -> list[Path]:
        """The figures, written into ``directory``; their paths."""

    def blocks(self, findings: Any) -> list[list[str]]:
        """The REPORT section's blocks of lines after its opening paragraph (findings,
        tables, sub-sections)."""

    def cli_lines(self, findings: Any) -> list[str]:
        """One line per finding for the command line."""

    def cli_cases(self, findings: Any) -> tuple[str, list[dict[str, Any]]]:
        """The findings as plain data for ``--json``, and the key they go under."""


@dataclass(frozen=True)
class StudySpec:
    """A study as the command line offers it.

    Attributes:
        name: its command (``vlm-case study NAME``) and the name of its REPORT section.
        study: the module that implements :class:`Study`.
        help: one line for the command line.
        quick_help: what ``--quick`` runs.
        default_seeds: the seeds it runs unless told.
    """

    name: str
    study: Study
    help: str
    quick_help: str
    default_seeds: tuple[int, ...] = (0, 1, 2)


@dataclass(frozen=True)
class StudyResult:
    """What a study run wrote.

    Attributes:
        out: the study's folder.
        runs: its distinct planned runs.
        sweep: what the sweep ran and skipped.
        measures: each stored run's measures.
        findings: their summary.
        files: the tables, figures and report written.
        wall_s: wall time of the whole study run.
    """

    out: Path
    runs: int
    sweep: SweepSummary
    measures: list[Any]
    findings: Any
    files: list[Path]
    wall_s: float


@dataclass(frozen=True, slots=True)
class StudyOptions:
    """How a study is run (the command line's options).

    Attributes:
        seeds: the seeds (the study's default if None).
        quick: the study's small form, for a smoke test.
        executor, workers, address: where the runs run.
        progress: show a progress bar (None: on a terminal).
        report: the REPORT.md to put the section in (default ``OUT/REPORT.md``).
    """

    seeds: tuple[int, ...] | None = None
    quick: bool = False
    executor: ExecutorKind = ExecutorKind.LOCAL
    workers: int = 1
    address: str | None = None
    progress: bool | None = None
    report: Path | None = None


def run_and_finding_tables(name: str) -> Callable[[StudyData], dict[str, list[dict[str, Any]]]]:
    """A study's ``tables``: a row per run (``NAME_runs.csv``, each measure's ``row()``) and
    per finding (``NAME_study.csv``, each finding's ``row()``; the findings a list)."""

    def tables(data: StudyData) -> dict[str, list[dict[str, Any]]]:
        return {
            f"{name}_runs.csv": [measure.row() for measure in data.measures],
            f"{name}_study.csv": [finding.row() for finding in data.findings],
        }

    return tables


def finding_rows(findings: list[Any]) -> tuple[str, list[dict[str, Any]]]:
    """A study's ``cli_cases`` for findings that are a list of rows: each ``row()``, under
    ``cases``."""
    return "cases", [finding.row() for finding in findings]


def run_study(
    spec: StudySpec, out: Path, config: VlmCaseConfig, options: StudyOptions | None = None
) -> StudyResult:
    """Sweep the study into ``out/store``; write its CSVs, figures and REPORT section.

    The steps are those of the module docstring.
    """
    study = spec.study
    chosen = options if options is not None else StudyOptions()
    seeds = chosen.seeds if chosen.seeds is not None else spec.default_seeds
    start = time.perf_counter()
    # 1. Plan.
    planned = study.plan(config, seeds, chosen.quick)
    out.mkdir(parents=True, exist_ok=True)
    # 2. Sweep what the store lacks, read back what it holds.
    stored = sweep_and_read(
        [item.run for item in planned],
        out / "store",
        executor=chosen.executor,
        workers=chosen.workers,
        address=chosen.address,
        progress=chosen.progress,
        logs=study.NEEDS_LOGS,
    )
    # 3. Measure and summarise.
    measures = [
        study.measure(item, stored.records[item.run.key], stored.logs.get(item.run.key, {}))
        for item in planned
        if item.run.key in stored.records
    ]
    findings = study.summarise(measures)
    # 4. Tables, figures, the REPORT section.
    data = StudyData(measures, findings, stored.logs)
    figures = study.figures(data, out / "figures")
    intro = study.INTRO.format(seeds=", ".join(map(str, seeds)), runs=len(measures))
    body = study_section(study.TITLE, intro, *study.blocks(findings))

    def section(report_dir: Path) -> str:
        return "\n".join([body, *figure_links(figures, report_dir)])

    files = write_study_outputs(
        out,
        spec.name,
        study.tables(data),
        figures,
        section,
        chosen.report,
        len(planned) - len(measures),
    )
    return StudyResult(
        out=out,
        runs=len({item.run.key for item in planned}),
        sweep=stored.sweep,
        measures=measures,
        findings=findings,
        files=files,
        wall_s=time.perf_counter() - start,
    )
