"""The paper's Tables 2-5 from stored runs, alone and beside the published values.

Each table is a :class:`TableSpec`: its conditions, its controllers and its metric columns,
as the paper prints them. :func:`build_table` fills one from run summaries; the writers
render it as CSV, Markdown and LaTeX (booktabs), with or without the published values
(``analysis/data/``, shipped with attribution).

A cell differs from the paper (marked ``†``) when:

- success rate: the two values differ (as printed, two decimals);
- failures per km: by more than ``max(0.1, 25 %)`` of the paper's value;
- a mean +/- std metric: our mean lies outside the paper's mean +/- its std (or a small
  absolute tolerance where the paper's std is smaller: 0.1 s, 0.02 m, 0.005 m, 1 km/h, 1 m).

The paper prints ``n/a`` for VLM-MPC's lateral metrics (its lateral tracker is separate);
there is nothing to compare there, and ours are printed as measured.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from vlm_case.analysis.aggregate import CellMetrics, Stat, by_cell
from vlm_case.scenarios.paper import (
    CONDITIONS,
    CONTROLLER_LABELS,
    GROUP_CONDITIONS,
    GROUP_CONTROLLERS,
    Group,
)
from vlm_case.sim.scenario import ScenarioGroup

CONDITION_LABELS: dict[str, str] = {c.condition_id: c.label for c in CONDITIONS.values()}
"""Conditions as the tables print them."""

MARK = "†"


@dataclass(frozen=True)
class Value:
    """A table cell: a number with an optional spread, or nothing (``n/a``)."""

    mean: float
    std: float | None = None

    @property
    def missing(self) -> bool:
        """No value (``n/a``)."""
        return not math.isfinite(self.mean)


NA = Value(math.nan)


@dataclass(frozen=True)
class Metric:
    """A column: its header, how to read it from a cell, how it is printed and compared."""

    header: str
    published: str
    read: Callable[[CellMetrics], Value]
    digits: int
    tolerance: float
    kind: str = "stat"  # "rate" (success), "per_km" (failures/km), "stat" (mean +/- std)

    def text(self, value: Value) -> str:
        """The value as printed."""
        if value.missing:
            return "n/a"
        if value.std is None or not math.isfinite(value.std):
            return f"{value.mean:.{self.digits}f}"
        return f"{value.mean:.{self.digits}f} +/- {value.std:.{self.digits}f}"

    def differs(self, ours: Value, paper: Value) -> bool:
        """Whether ours differs from the paper's (see module docstring)."""
        if ours.missing or paper.missing:
            return False
        delta = abs(ours.mean - paper.mean)
        if self.kind == "rate":
            return round(ours.mean, 2) != round(paper.mean, 2)
        if self.kind == "per_km":
            return delta > max(self.tolerance, 0.25 * abs(paper.mean))
        return delta > max(paper.std or 0.0, self.tolerance)


def _stat(pick: Callable[[CellMetrics], Stat]) -> Callable[[CellMetrics], Value]:
    def read(cell: CellMetrics) -> Value:
        stat = pick(cell)
        return Value(stat.mean, stat.std) if stat.n else NA

    return read


SUCCESS = Metric("Success (%)", "Success (%)", lambda c: Value(c.success_pct), 2, 0.0, "rate")
FAILURES = Metric("Failure/km", "Failure/km", lambda c: Value(c.failures_per_km), 2, 0.1, "per_km")
MIN_TTC = Metric("Min TTC (s)", "Min TTC (s)", _stat(lambda c: c.min_ttc_s), 2, 0.1)
CLEARANCE = Metric(
    "Min clearance (m)", "Min clearance (m)", _stat(lambda c: c.min_clearance_m), 3, 0.02
)
LATERAL = Metric(
    "Mean |e_y| (m)", "Mean |e_y| (m)", _stat(lambda c: c.mean_abs_lateral_offset_m), 4, 0.005
)
SPEED = Metric("Mean speed (km/h)", "Mean speed (km/h)", _stat(lambda c: c.mean_speed_kph), 1, 1.0)
GAP = Metric("Mean gap (m)", "Mean gap (m)", _stat(lambda c: c.mean_gap_m), 1, 1.0)
GAP_CONVERGED = Metric(
    "Gap after convergence (m)", "", _stat(lambda c: c.mean_gap_converged_m), 1, 1.0
)


@dataclass(frozen=True)
class TableSpec:
    """One of the paper's closed-loop tables."""

    name: str
    title: str
    conditions: tuple[str, ...]
    controllers: tuple[str, ...]
    metrics: tuple[Metric, ...]
    published_file: str
    note: str


TABLES: tuple[TableSpec, ...] = (
    TableSpec(
        "table2_lead_brake",
        "Table 2: lead braking by condition and controller",
        GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING],
        GROUP_CONTROLLERS[Group.LEAD_BRAKING],
        (SUCCESS, FAILURES, MIN_TTC, CLEARANCE, LATERAL),
        "lead_brake_main.csv",
        "Min TTC over runs without a lane-keeping failure that closed on the lead; the rest "
        "over all runs.",
    ),
    TableSpec(
        "table3_no_lead",
        "Table 3: no lead by road surface and controller",
        GROUP_CONDITIONS[ScenarioGroup.NO_LEAD],
        GROUP_CONTROLLERS[Group.NO_LEAD],
        (SUCCESS, FAILURES, SPEED, CLEARANCE, LATERAL),
        "no_lead_main.csv",
        "Mean speed over successful runs; the rest over all runs.",
    ),
    TableSpec(
        "table4_constant_lead",
        "Table 4: constant lead by visibility condition and controller",
        GROUP_CONDITIONS[ScenarioGroup.CONSTANT_LEAD],
        GROUP_CONTROLLERS[Group.CONSTANT_LEAD],
        (SUCCESS, GAP, GAP_CONVERGED, CLEARANCE, LATERAL),
        "constant_lead_main.csv",
        "Mean gaps over successful runs (after convergence: the run's second half); the rest "
        "over all runs.",
    ),
    TableSpec(
        "table5_ablation",
        "Table 5: ablation on lead braking",
        GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING],
        GROUP_CONTROLLERS[Group.ABLATION],
        (SUCCESS, FAILURES, MIN_TTC, CLEARANCE, LATERAL),
        "lead_brake_ablation.csv",
        "Visibility-only and friction-only adapt one parameter, the other frozen at its "
        "nominal value.",
    ),
)
"""Tables 2-5 of the paper."""


def _parse_published(text: str) -> Value:
    text = text.strip()
    if not text or text == "n/a":
        return NA
    if "+/-" in text:
        mean, std = text.split("+/-")
        return Value(float(mean), float(std))
    return Value(float(text))


def published_csv(name: str) -> str:
    """The text of one of the paper's result tables shipped in ``analysis/data``."""
    return resources.files("vlm_case.analysis").joinpath("data", name).read_text(encoding="utf-8")


def published_values(spec: TableSpec) -> dict[tuple[str, str], dict[str, Value]]:
    """The paper's values of a table: (condition, controller) -> column header -> value."""
    text = published_csv(spec.published_file)
    by_label = {label: name for name, label in CONTROLLER_LABELS.items()}
    out: dict[tuple[str, str], dict[str, Value]] = {}
    condition = ""
    for row in csv.DictReader(io.StringIO(text)):
        if row["Condition"]:
            condition = row["Condition"].split()[0]
        controller = by_label[row["Controller"]]
        out[(condition, controller)] = {
            key: _parse_published(value)
            for key, value in row.items()
            if key not in {"Condition", "Controller"}
        }
    return out


@dataclass(frozen=True)
class TableRow:
    """One row: a condition and controller, our values, the paper's, and which differ."""

    condition: str
    controller: str
    runs: int
    ours: tuple[Value, ...]
    paper: tuple[Value, ...]
    differs: tuple[bool, ...]


@dataclass(frozen=True)
class Table:
    """A filled table."""

    spec: TableSpec
    rows: tuple[TableRow, ...]

    @property
    def differences(self) -> int:
        """Cells that differ from the paper."""
        return sum(sum(row.differs) for row in self.rows)


def build_table(spec: TableSpec, summaries: list[dict[str, Any]]) -> Table:
    """Fill ``spec`` from run summaries (cells without runs are left out)."""
    cells = by_cell(summaries)
    paper = published_values(spec)
    rows = []
    for condition in spec.conditions:
        for controller in spec.controllers:
            cell = cells.get((condition, controller))
            if cell is None:
                continue
            ours = tuple(metric.read(cell) for metric in spec.metrics)
            published = paper.get((condition, controller), {})
            theirs = tuple(published.get(metric.published, NA) for metric in spec.metrics)
            differs = tuple(
                metric.differs(a, b)
                for metric, a, b in zip(spec.metrics, ours, theirs, strict=True)
            )
            rows.append(TableRow(condition, controller, cell.runs, ours, theirs, differs))
    return Table(spec, tuple(rows))


def _cell(metric: Metric, ours: Value, paper: Value, differs: bool, beside: bool) -> str:
    text = metric.text(ours)
    if beside and metric.published:
        text += f" ({metric.text(paper)})" + (f" {MARK}" if differs else "")
    return text


def to_markdown(table: Table, *, beside: bool) -> str:
    """The table in Markdown (with the paper's values in parentheses when ``beside``)."""
    spec = table.spec
    headers = [
        "Condition",
        "Controller",
        "Runs",
        *(m.header.replace("|", "\\|") for m in spec.metrics),
    ]
    lines = [
        f"**{spec.title}**" + (" (ours, and the paper's in parentheses)" if beside else ""),
        "",
        "| " + " | ".join(headers) + " |",
        "| " + " | ".join(["---", "---"] + ["---:"] * (len(headers) - 2)) + " |",
    ]
    for row in table.rows:
        cells = [
            _cell(m, a, b, d, beside)
            for m, a, b, d in zip(spec.metrics, row.ours, row.paper, row.differs, strict=True)
        ]
        label = CONDITION_LABELS.get(row.condition, row.condition)
        name = CONTROLLER_LABELS.get(row.controller, row.controller)
        lines.append("| " + " | ".join([label, name, str(row.runs), *cells]) + " |")
    lines += ["", f"_{spec.note}_"]
    if beside:
        lines.append(f"_{MARK}: differs from the paper beyond its spread (see the tables module)._")
    return "\n".join(lines) + "\n"


def to_csv(table: Table, *, beside: bool) -> str:
    """The table as CSV: one row per cell and metric (mean, std; the paper's and the mark)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    header = ["condition", "controller", "runs", "metric", "mean", "std"]
    if beside:
        header += ["paper_mean", "paper_std", "differs"]
    writer.writerow(header)

    def number(value: float | None) -> str:
        return "" if value is None or not math.isfinite(value) else repr(round(value, 6))

    for row in table.rows:
        for metric, ours, paper, differs in zip(
            table.spec.metrics, row.ours, row.paper, row.differs, strict=True
        ):
            line = [
                row.condition,
                row.controller,
                row.runs,
                metric.header,
                number(ours.mean),
                number(ours.std),
            ]
            if beside:
                line += [number(paper.mean), number(paper.std), "yes" if differs else "no"]
            writer.writerow(line)
    return buffer.getvalue()


def _tex(text: str) -> str:
    return (
        text.replace("\\", "\\textbackslash{}")
        .replace("|e_y|", "$|e_y|$")
        .replace("%", "\\%")
        .replace("&", "\\&")
        .replace("_", "\\_")
        .replace("$|e\\_y|$", "$|e_y|$")
        .replace("+/-", "$\\pm$")
        .replace(MARK, "$^\\dagger$")
    )


def to_latex(table: Table, *, beside: bool) -> str:
    """The table as a LaTeX ``tabular`` with booktabs rules."""
    spec = table.spec
    headers = ["Condition", "Controller", "Runs", *(m.header for m in spec.metrics)]
    lines = [
        "% " + spec.title + (" (ours, the paper's in parentheses)" if beside else ""),
        "\\begin{tabular}{ll" + "r" * (len(headers) - 2) + "}",
        "\\toprule",
        " & ".join(_tex(h) for h in headers) + " \\\\",
        "\\midrule",
    ]
    previous = None
    for row in table.rows:
        if previous is not None and row.condition != previous:
            lines.append("\\midrule")
        label = (
            CONDITION_LABELS.get(row.condition, row.condition) if row.condition != previous else ""
        )
        previous = row.condition
        cells = [
            _cell(m, a, b, d, beside)
            for m, a, b, d in zip(spec.metrics, row.ours, row.paper, row.differs, strict=True)
        ]
        name = CONTROLLER_LABELS.get(row.controller, row.controller)
        lines.append(" & ".join(_tex(c) for c in [label, name, str(row.runs), *cells]) + " \\\\")
    lines += ["\\bottomrule", "\\end{tabular}"]
    return "\n".join(lines) + "\n"


def write_tables(summaries: list[dict[str, Any]], directory: Path) -> list[Table]:
    """Write each of Tables 2-5 that the runs fill, alone and beside the paper, in CSV,
    Markdown and LaTeX (``DIR/table2_lead_brake.md``, ``DIR/table2_lead_brake_vs_paper.md``,
    ...); returns the filled tables."""
    directory.mkdir(parents=True, exist_ok=True)
    filled = []
    for spec in TABLES:
        table = build_table(spec, summaries)
        if not table.rows:
            continue
        filled.append(table)
        for beside, suffix in ((False, ""), (True, "_vs_paper")):
            for render, extension in ((to_csv, "csv"), (to_markdown, "md"), (to_latex, "tex")):
                path = directory / f"{spec.name}{suffix}.{extension}"
                path.write_text(render(table, beside=beside), encoding="utf-8")
    return filled
