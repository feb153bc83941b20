"""The surface-transition study (:class:`~.protocol.Study`): its transitions, plan and
measures from :mod:`.transitions`, its tables, figure and REPORT section here."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from vlm_case.analysis.plotting import pyplot, save_figure
from vlm_case.analysis.sections import formatted, markdown_table
from vlm_case.experiments.studies.protocol import StudyData, finding_rows, run_and_finding_tables
from vlm_case.experiments.studies.transitions import (
    VIEW_RANGE_M,
    Arm,
    CaseResult,
    Direction,
    PlannedRun,
    RunMeasures,
    first_curve,
    measure_run,
    plan_study,
    summarise_cases,
)
from vlm_case.loop.log_schema import RunLog
from vlm_case.sim.route import Route, load_route

NEEDS_LOGS = True  # speeds along the curve, where the context switched


plan = plan_study


@functools.lru_cache(maxsize=8)
def _route(town: str) -> Route:
    return load_route(town)


def measure(item: PlannedRun, record: dict[str, Any], log: RunLog) -> RunMeasures:
    """A run's measures around the change and the curve (:func:`~.transitions.measure_run`)."""
    return measure_run(item, record, log, _route(item.transition.town))


summarise = summarise_cases


ARM_COLOURS = {
    Arm.CAMERA: "#1b7837",
    Arm.VIEW_ORACLE: "#762a83",
    Arm.ORACLE: "#2166ac",
    Arm.WHEELS: "#b2182b",
}


CASE_HEADERS = (
    "town",
    "change",
    "before curve",
    "context",
    "success",
    "within limit",
    "speed at change",
    "at curve entry",
    "at sharpest",
    "curve limit",
    "max speed / limit",
    "context switch from change (m)",
    "min clearance (m)",
)


def _case_cells(r: CaseResult) -> tuple[object, ...]:
    t, m = r.transition, r.means
    speeds = ("speed_at_change_kph", "speed_at_curve_kph", "speed_at_peak_kph", "curve_limit_kph")
    return (
        t.town,
        t.direction.value.replace("_", " "),
        f"{t.distance_m:g} m",
        r.arm,
        f"{r.successes}/{r.runs}",
        f"{r.within_limit}/{r.runs}",
        *(formatted(m[name], 1) for name in speeds),
        formatted(m["peak_speed_ratio"], 2),
        formatted(m["switch_m"], 1),
        formatted(m["min_clearance_m"], 2),
    )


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


TITLE = "Beyond the paper: does the car slow before the snow?"
INTRO = f"""
CASE-MPC on each town's curve with the road changing surface before it (`vlm-case study
transitions`); the camera renders the new surface where it begins. Contexts: `camera` = the
embedded classifier on the rendered frames every 2 s; `view-oracle` = the least-grip surface
within {VIEW_RANGE_M:g} m ahead, exact, every 2 s; `oracle` = the surface under the wheels, exact,
every 2 s; `wheels` = the surface under the wheels at every control step (20 Hz). Speeds in
km/h, means over seeds {{seeds}} ({{runs}} runs); the curve limit is sqrt(mu g / |kappa|) at the
curve's sharpest point on its true surface; the context switch is where the context in force
first held the new surface, from the change (negative: before the wheels reached it); 'within
limit' counts the runs whose speed stayed at or below the local friction-limited speed all
through the curve.
"""
"""The section's opening paragraph (a template of the seeds and runs)."""


def blocks(results: list[CaseResult]) -> list[list[str]]:
    """The section's findings and table."""
    return [_findings(results), markdown_table(CASE_HEADERS, map(_case_cells, results))]


def figures(data: StudyData, directory: Path) -> list[Path]:
    """Speed against the distance to the curve (dry to snow, the first seed, one panel per
    town and distance), each arm a line, with the change and the curve's limit marked."""
    measures: list[RunMeasures] = data.measures
    logs = data.logs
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


tables = run_and_finding_tables("transitions")


def cli_lines(results: list[CaseResult]) -> list[str]:
    """A line per transition and context source."""
    return [
        f"{r.transition.scenario_id} {r.arm}: {r.successes}/{r.runs} success, "
        f"{r.means['speed_at_peak_kph']:.1f} km/h at the sharpest point "
        f"(limit {r.means['curve_limit_kph']:.1f})"
        for r in results
    ]


cli_cases = finding_rows
