"""Figures of one stored run: bird's-eye path coloured by speed, e_y, speed and gap by distance.

Plotting reads only stored results (never simulates), so a figure always shows a run that
exists on disk.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from vlm_case.loop.storage import StoredRun
from vlm_case.sim.route import load_route


def plot_run(run: StoredRun, out_path: Path) -> Path:
    """Draw a run to a PNG file and return its path."""
    log = run.log
    summary = run.summary
    route = load_route(str(summary["town"]))
    s = log["s_m"]
    distance = s - route.route_start_s_m
    figure = plt.figure(figsize=(12, 7), constrained_layout=True)
    grid = figure.add_gridspec(3, 2, width_ratios=(1.1, 1.0))
    birds_eye = figure.add_subplot(grid[:, 0])
    course_s = np.linspace(s.min(), min(s.max() + 30.0, route.end_s_m), 800)
    cx, cy = route.position_at(course_s)
    heading = route.heading_at(course_s)
    half = 0.5 * route.lane_width_at(course_s)
    for side in (-1.0, 1.0):
        birds_eye.plot(
            cx - side * half * np.sin(heading),
            cy + side * half * np.cos(heading),
            color="0.4",
            linewidth=0.8,
        )
    points = birds_eye.scatter(
        log["x_m"], log["y_m"], c=3.6 * log["speed_mps"], s=3, cmap="viridis"
    )
    if np.isfinite(log["lead_s_m"]).any():
        lx, ly = route.position_at(log["lead_s_m"][np.isfinite(log["lead_s_m"])])
        birds_eye.plot(lx, ly, color="tab:red", linewidth=0.8, alpha=0.6, label="lead")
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
    for row, (label, values) in enumerate(panels):
        axis = figure.add_subplot(grid[row, 1])
        axis.plot(distance, values, linewidth=1.0)
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
        if row == 0:
            width = float(run.config.get("vehicle", {}).get("width_m", 1.9))
            limit = 0.5 * (float(np.median(route.lane_width_m)) - width)
            axis.axhline(limit, color="tab:red", linewidth=0.6, linestyle="--")
            axis.axhline(-limit, color="tab:red", linewidth=0.6, linestyle="--")
        if row == 2 and not np.isfinite(values).any():
            axis.text(0.5, 0.5, "no lead", transform=axis.transAxes, ha="center")
    axis.set_xlabel("distance along the route (m; < 0 = run-up)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out_path, dpi=110)
    plt.close(figure)
    return out_path
