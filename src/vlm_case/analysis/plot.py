"""Figures of one stored run: bird's-eye path coloured by speed, e_y, speed and gap by distance.

A failed run's overrun (driven on after its outcome, to where the paper ends a failed run)
is shaded.

Plotting reads only the stored run (never the route or the simulator): the lane is rebuilt
from the logged pose and lane-frame offsets, so a figure always shows the run on disk.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlm_case.analysis.plotting import pyplot
from vlm_case.episode.storage import StoredRun


def plot_run(run: StoredRun, out_path: Path) -> Path:
    """Draw a run to a PNG file and return its path."""
    plt = pyplot()
    log = run.log
    summary = run.summary
    s = log["s_m"]
    distance = s - float(summary["route_start_s_m"])
    figure = plt.figure(figsize=(12, 7), constrained_layout=True)
    grid = figure.add_gridspec(3, 2, width_ratios=(1.1, 1.0))
    birds_eye = figure.add_subplot(grid[:, 0])
    # The lane is rebuilt from the log itself: centre = ego - e_y n, at the lane heading.
    lane_heading = log["yaw_rad"] - log["heading_error_rad"]
    centre_x = log["x_m"] + log["lateral_offset_m"] * np.sin(lane_heading)
    centre_y = log["y_m"] - log["lateral_offset_m"] * np.cos(lane_heading)
    half = 0.5 * log["lane_width_m"]
    for side in (-1.0, 1.0):
        birds_eye.plot(
            centre_x - side * half * np.sin(lane_heading),
            centre_y + side * half * np.cos(lane_heading),
            color="0.4",
            linewidth=0.8,
        )
    points = birds_eye.scatter(
        log["x_m"], log["y_m"], c=3.6 * log["speed_mps"], s=3, cmap="viridis"
    )
    if np.isfinite(log["lead_x_m"]).any():
        birds_eye.plot(
            log["lead_x_m"],
            log["lead_y_m"],
            color="tab:red",
            linewidth=0.8,
            alpha=0.7,
            label="lead",
        )
        birds_eye.legend(loc="best")
    figure.colorbar(points, ax=birds_eye, label="speed (km/h)")
    birds_eye.set_aspect("equal", adjustable="datalim")
    birds_eye.set_xlabel("x (m)")
    birds_eye.set_ylabel("y (m)")
    birds_eye.set_title(
        f"{summary['scenario_id']} · {summary['controller']} · seed {summary['seed']}: "
        f"{summary['outcome']}"
    )
    panels = [
        ("lateral offset e_y (m)", log["lateral_offset_m"]),
        ("speed (km/h)", 3.6 * log["speed_mps"]),
        ("gap to lead (m)", log["gap_m"]),
    ]
    first = None
    overrun = np.flatnonzero(log["after_outcome"])
    for row, (label, values) in enumerate(panels):
        axis = figure.add_subplot(grid[row, 1], sharex=first)
        first = first if first is not None else axis
        axis.plot(distance, values, linewidth=1.0)
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        if overrun.size:
            # After a failure the run was driven on to the paper's end of it: shade that.
            axis.axvspan(distance[overrun[0]], distance[-1], color="tab:red", alpha=0.12)
        if row == 0:
            width = float(run.config.get("vehicle", {}).get("width_m", 1.9))
            limit = 0.5 * (float(np.median(log["lane_width_m"])) - width)
            axis.axhline(limit, color="tab:red", linewidth=0.6, linestyle="--")
            axis.axhline(-limit, color="tab:red", linewidth=0.6, linestyle="--")
        if row == 2 and not np.isfinite(values).any():
            axis.text(0.5, 0.5, "no lead", transform=axis.transAxes, ha="center")
            axis.set_yticks([])
    axis.set_xlabel("distance along the route (m; < 0 = run-up)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path, dpi=110)
    plt.close(figure)
    return out_path
