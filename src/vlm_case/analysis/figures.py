"""The paper's Figures 5-8, drawn from a result store alone (PNG and PDF).

- Figure 5: run outcomes of the lead-braking group by condition and controller (the paper's
  count of outcomes, ``paper_outcome``).
- Figure 6: trajectories under snow (C3) in lead braking, straightened along the lane: each
  controller's lateral offset and speed from the lead's brake on, each town at its highest
  stored lead speed.
- Figure 7: speed along the route without a lead on snow (N3), each town and speed.
- Figure 8: the following gap along the route under falling visibility (L1-L5), each town at
  its highest stored speed, one panel per controller.

Each figure uses the runs of one seed (the smallest stored) where it draws traces; a figure
whose runs are not in the store is skipped, and its absence is reported.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from vlm_case.analysis.plotting import pyplot, save_figure
from vlm_case.analysis.tables import CONDITION_LABELS
from vlm_case.experiments.store import ResultStore
from vlm_case.scenarios.paper import (
    CONTROLLER_LABELS,
    GROUP_CONDITIONS,
    GROUP_CONTROLLERS,
    TOWN_SPEEDS_KPH,
    Group,
)
from vlm_case.sim.scenario import ScenarioGroup

OUTCOME_COLOURS = {
    "success": "#4c9a2a",
    "unsafe_stop": "#e0a100",
    "collision": "#b2182b",
    "lane_departure": "#2166ac",
    "heading_error": "#7b3294",
    "timeout": "#999999",
}
CONTROLLER_COLOURS = {
    "base-mpc": "#d6604d",
    "vlm-mpc": "#8073ac",
    "fixed-envelope-mpc": "#4393c3",
    "visibility-only-mpc": "#92c5de",
    "friction-only-mpc": "#f4a582",
    "case-mpc": "#1b7837",
}


def _find(
    records: list[dict[str, Any]], condition: str, controller: str, town: str, speed: float
) -> dict[str, Any] | None:
    """The stored run of a paper scenario with the smallest seed, or None."""
    matches = [
        r
        for r in records
        if r["condition"] == condition
        and r["controller"] == controller
        and r["town"] == town
        and abs(float(r["swept_speed_kph"]) - speed) < 1e-6
    ]
    return min(matches, key=lambda r: int(r["seed"])) if matches else None


def _top_speed(records: list[dict[str, Any]], condition: str, town: str) -> float | None:
    """The highest swept speed stored for a condition on a town (the paper draws its top)."""
    speeds = [
        float(r["swept_speed_kph"])
        for r in records
        if r["condition"] == condition and r["town"] == town
    ]
    return max(speeds) if speeds else None


def _progress_pct(record: dict[str, Any], s_m: np.ndarray) -> np.ndarray:
    start, end = float(record["route_start_s_m"]), float(record["route_end_s_m"])
    progress: np.ndarray = 100.0 * (s_m - start) / (end - start)
    return progress


def figure5_outcomes(records: list[dict[str, Any]], directory: Path) -> list[Path]:
    """Outcome counts per condition and controller in lead braking."""
    plt = pyplot()
    conditions = GROUP_CONDITIONS[ScenarioGroup.LEAD_BRAKING]
    braking = [r for r in records if r["condition"] in conditions]
    controllers = [
        c
        for c in GROUP_CONTROLLERS[Group.LEAD_BRAKING]
        if any(r["controller"] == c for r in braking)
    ]
    if not controllers:
        return []
    outcomes = [o for o in OUTCOME_COLOURS if any(r["paper_outcome"] == o for r in braking)]
    figure, axes = plt.subplots(1, len(conditions), figsize=(12, 3.8), sharey=True)
    for axis, condition in zip(axes, conditions, strict=True):
        bottom = np.zeros(len(controllers))
        for outcome in outcomes:
            counts = np.array(
                [
                    sum(
                        r["condition"] == condition
                        and r["controller"] == c
                        and r["paper_outcome"] == outcome
                        for r in braking
                    )
                    for c in controllers
                ],
                dtype=float,
            )
            axis.bar(
                range(len(controllers)),
                counts,
                bottom=bottom,
                color=OUTCOME_COLOURS[outcome],
                label=outcome.replace("_", " "),
            )
            bottom += counts
        axis.set_xticks(range(len(controllers)))
        axis.set_xticklabels(
            [CONTROLLER_LABELS[c].replace(" (Ours)", "") for c in controllers],
            rotation=20,
            ha="right",
            fontsize=8,
        )
        axis.set_title(CONDITION_LABELS[condition])
    from matplotlib.ticker import MaxNLocator

    axes[0].set_ylabel("runs")
    axes[0].yaxis.set_major_locator(MaxNLocator(integer=True))
    handles, names = axes[0].get_legend_handles_labels()
    figure.legend(handles, names, loc="center right", fontsize=8)
    figure.suptitle("Run outcomes in lead braking by condition and controller")
    figure.tight_layout(rect=(0.0, 0.0, 0.87, 1.0))
    return save_figure(figure, directory, "figure5_lead_brake_outcomes")


def figure6_trajectories(
    store: ResultStore, records: list[dict[str, Any]], directory: Path, vehicle_width_m: float
) -> list[Path]:
    """Trajectories under snow in lead braking, straightened along the lane: the lateral
    offset (top) and the speed (bottom) against the distance from where the lead brakes."""
    plt = pyplot()
    panels = [
        (town, speed)
        for town in TOWN_SPEEDS_KPH
        if (speed := _top_speed(records, "C3", town)) is not None
    ]
    found = {
        (town, c): _find(records, "C3", c, town, speed)
        for town, speed in panels
        for c in GROUP_CONTROLLERS[Group.LEAD_BRAKING]
    }
    if not any(found.values()):
        return []
    figure, axes = plt.subplots(
        2, len(panels), figsize=(6 * len(panels), 6.5), sharex="col", squeeze=False
    )
    for column, (town, speed) in enumerate(panels):
        offset_axis, speed_axis = axes[0, column], axes[1, column]
        width = None
        for controller in GROUP_CONTROLLERS[Group.LEAD_BRAKING]:
            record = found[(town, controller)]
            if record is None:
                continue
            log = store.log(record["key"])
            braking = np.flatnonzero(log["lead_accel_mps2"] < -0.5)
            s_brake = float(log["s_m"][braking[0]]) if braking.size else float(log["s_m"][0])
            keep = log["s_m"] >= s_brake - 50.0
            s = log["s_m"][keep] - s_brake
            colour = CONTROLLER_COLOURS[controller]
            label = f"{CONTROLLER_LABELS[controller]}: {record['paper_outcome']}"
            offset_axis.plot(s, log["lateral_offset_m"][keep], color=colour, label=label)
            offset_axis.plot(s[-1], log["lateral_offset_m"][keep][-1], "o", color=colour)
            speed_axis.plot(s, 3.6 * log["speed_mps"][keep], color=colour)
            width = float(np.median(log["lane_width_m"]))
        if width is not None:
            edge, side = 0.5 * width, 0.5 * (width - vehicle_width_m)
            for sign in (-1.0, 1.0):
                offset_axis.axhline(sign * edge, color="k", linewidth=0.9)
                offset_axis.axhline(sign * side, color="k", linewidth=0.6, linestyle=":")
        offset_axis.set_title(f"{town}, lead at {speed:.0f} km/h, C3 snow")
        offset_axis.set_ylabel("lateral offset e_y (m)")
        offset_axis.legend(fontsize=7, loc="lower left")
        speed_axis.set_ylabel("speed (km/h)")
        speed_axis.set_xlabel("distance from the lead's brake (m)")
    figure.suptitle(
        "Trajectories under snow (C3) in lead braking: lane edges solid, the vehicle's side "
        "on the edge dotted"
    )
    figure.tight_layout()
    return save_figure(figure, directory, "figure6_lead_brake_snow_trajectories")


def _trace_grid(
    store: ResultStore,
    records: list[dict[str, Any]],
    panels: list[tuple[str, float, str]],
    lines: list[tuple[str, str, str]],
    column: str,
    scale: float,
    labels: tuple[str, str],
    output: tuple[Path, str],
) -> list[Path]:
    """Traces of ``column`` along the route: one panel per (town, speed, title), one line per
    (condition, controller, label)."""
    plt = pyplot()
    panels = [
        (town, speed, title)
        for town, speed, title in panels
        if any(_find(records, cond, ctrl, town, speed) for cond, ctrl, _ in lines)
    ]
    if not panels:
        return []
    columns = min(3, len(panels))
    rows = int(np.ceil(len(panels) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(4.2 * columns, 3.2 * rows), squeeze=False)
    for axis, (town, speed, title) in zip(axes.flat, panels, strict=False):
        for condition, controller, label in lines:
            record = _find(records, condition, controller, town, speed)
            if record is None:
                continue
            log = store.log(record["key"])
            axis.plot(
                _progress_pct(record, log["s_m"]),
                scale * log[column],
                label=label,
                color=CONTROLLER_COLOURS.get(controller),
                linewidth=1.0,
            )
        axis.set_title(title, fontsize=9)
        axis.set_xlabel("route completion (%)")
        axis.set_ylabel(labels[0])
        axis.set_xlim(-15, 105)
    for axis in list(axes.flat)[len(panels) :]:
        axis.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    figure.suptitle(labels[1])
    figure.tight_layout()
    return save_figure(figure, *output)


def figure7_snow_speed(
    store: ResultStore, records: list[dict[str, Any]], directory: Path
) -> list[Path]:
    """Speed along the route without a lead on snow."""
    panels = [
        (town, speed, f"{town}, target {speed:.0f} km/h")
        for town, speeds in TOWN_SPEEDS_KPH.items()
        for speed in speeds
    ]
    lines = [("N3", c, CONTROLLER_LABELS[c]) for c in GROUP_CONTROLLERS[Group.NO_LEAD]]
    return _trace_grid(
        store,
        records,
        panels,
        lines,
        "speed_mps",
        3.6,
        ("speed (km/h)", "Ego speed without a lead on snow (N3)"),
        (directory, "figure7_no_lead_snow_speed"),
    )


def figure8_following_gap(
    store: ResultStore, records: list[dict[str, Any]], directory: Path
) -> list[Path]:
    """The following gap along the route as visibility falls: a figure per town at its top
    speed, a panel per controller, a line per condition."""
    plt = pyplot()
    written: list[Path] = []
    for town in TOWN_SPEEDS_KPH:
        speed = _top_speed(records, "L1", town)
        if speed is None:
            continue
        controllers = GROUP_CONTROLLERS[Group.LEAD_BRAKING]
        figure, axes = plt.subplots(
            1, len(controllers), figsize=(4.0 * len(controllers), 3.4), sharey=True
        )
        drawn = False
        for axis, controller in zip(axes, controllers, strict=True):
            for condition in GROUP_CONDITIONS[ScenarioGroup.CONSTANT_LEAD]:
                record = _find(records, condition, controller, town, speed)
                if record is None:
                    continue
                log = store.log(record["key"])
                gap = np.where(np.isfinite(log["gap_m"]), log["gap_m"], np.nan)
                axis.plot(
                    _progress_pct(record, log["s_m"]),
                    gap,
                    label=CONDITION_LABELS[condition],
                    linewidth=1.0,
                )
                drawn = True
            axis.set_title(CONTROLLER_LABELS[controller], fontsize=9)
            axis.set_xlabel("route completion (%)")
            axis.set_xlim(-15, 105)
        if not drawn:
            plt.close(figure)
            continue
        axes[0].set_ylabel("gap to the lead (m)")
        axes[-1].legend(fontsize=7)
        figure.suptitle(f"Following gap under falling visibility, {town} at {speed:.0f} km/h")
        figure.tight_layout()
        written += save_figure(figure, directory, f"figure8_constant_lead_gap_{town}")
    return written


FigureMaker = Callable[[ResultStore, list[dict[str, Any]], Path], list[Path]]


def write_figures(
    store: ResultStore,
    records: list[dict[str, Any]],
    directory: Path,
    vehicle_width_m: float,
) -> dict[str, list[Path]]:
    """Draw every figure the runs allow; figure name -> files written (empty: no runs).

    Args:
        vehicle_width_m: the ego's width, for Figure 6's lane-edge lines.
    """
    directory.mkdir(parents=True, exist_ok=True)
    makers: dict[str, FigureMaker] = {
        "figure5": lambda _, r, d: figure5_outcomes(r, d),
        "figure6": lambda s, r, d: figure6_trajectories(s, r, d, vehicle_width_m),
        "figure7": figure7_snow_speed,
        "figure8": figure8_following_gap,
    }
    return {name: make(store, records, directory) for name, make in makers.items()}
