"""The paper's lead-braking group (C1-C3, two towns, three lead speeds) for every controller.

Run: ``python scripts/lead_braking_group.py [--seeds 0 1 2] [--workers 2] [--out FILE.json]``
(``--lead-efficiency`` and ``--lead-brake-mps2`` vary the lead for sensitivity studies;
``--context`` picks the context backend, the oracle unless told).

Every run is composed with :func:`vlm_case.episode.compose.compose_run` from the default
configuration, exactly as ``vlm-case run`` composes it; the script prints the paper's Table
3 and Table 5 columns per condition and controller, beside the published values, and the
outcome breakdown (SPEC's outcome, and the paper's count). It is a stopgap until
``vlm-case experiment run --group lead_brake`` (the experiments issue) replaces it.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends.registry import BACKENDS
from vlm_case.episode.compose import compose_run
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.scenarios.paper import TOWN_SPEEDS_KPH

CONTROLLERS = (
    "base-mpc",
    "vlm-mpc",
    "fixed-envelope-mpc",
    "visibility-only-mpc",
    "friction-only-mpc",
    "case-mpc",
)
CONDITIONS = ("C1", "C2", "C3")
LANE_KEEPING_FAILURES = {"lane_departure", "heading_error"}

PUBLISHED = {  # (success %, failures/km, min TTC s) from the paper's Tables 3 and 5
    ("C1", "base-mpc"): (100.0, 0.00, 1.51),
    ("C1", "vlm-mpc"): (100.0, 0.00, 3.48),
    ("C1", "fixed-envelope-mpc"): (100.0, 0.00, 2.72),
    ("C1", "visibility-only-mpc"): (100.0, 0.00, 2.74),
    ("C1", "friction-only-mpc"): (100.0, 0.00, 2.73),
    ("C1", "case-mpc"): (100.0, 0.00, 2.73),
    ("C2", "base-mpc"): (50.0, 1.50, 0.96),
    ("C2", "vlm-mpc"): (77.78, 0.70, 4.18),
    ("C2", "fixed-envelope-mpc"): (94.44, 0.17, 2.71),
    ("C2", "visibility-only-mpc"): (100.0, 0.00, 4.56),
    ("C2", "friction-only-mpc"): (94.44, 0.17, 2.93),
    ("C2", "case-mpc"): (100.0, 0.00, 4.76),
    ("C3", "base-mpc"): (5.56, 2.85, 0.27),
    ("C3", "vlm-mpc"): (50.0, 2.09, 3.42),
    ("C3", "fixed-envelope-mpc"): (50.0, 1.62, 2.39),
    ("C3", "visibility-only-mpc"): (50.0, 1.67, 3.53),
    ("C3", "friction-only-mpc"): (100.0, 0.00, 3.56),
    ("C3", "case-mpc"): (100.0, 0.00, 4.72),
}


Task = tuple[str, str, str, float, int, float, float, str]


def run_one(task: Task) -> dict[str, Any]:
    """One run's summary, with its wall time."""
    controller, town, condition, speed_kph, seed, efficiency, brake_mps2, backend = task
    default = VlmCaseConfig()
    config = replace(
        default,
        controller=replace(default.controller, name=controller),
        context=replace(default.context, backend=backend),
    )
    scenario = paper_scenario(town, condition, speed_kph, config.road)
    assert scenario.lead is not None
    lead = replace(scenario.lead, friction_efficiency=efficiency, brake_mps2=brake_mps2)
    scenario = replace(scenario, lead=lead)
    start = time.perf_counter()
    result = compose_run(config, scenario, seed=seed).drive()
    summary = result.summary()
    summary["wall_s"] = time.perf_counter() - start
    return summary


def _mean_std(values: list[float]) -> str:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return "n/a"
    return f"{np.mean(finite):.3f} +/- {np.std(finite):.3f}"


def table(summaries: list[dict[str, Any]]) -> str:
    """The paper's columns per condition and controller, ours beside the published."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for summary in summaries:
        groups[(summary["condition"], summary["controller"])].append(summary)
    lines = [
        "| cond | controller | success % (paper) | fail/km (paper) | min TTC s (paper) "
        "| min clearance m | mean abs e_y m | outcomes (paper's count) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for condition in CONDITIONS:
        for controller in CONTROLLERS:
            runs = groups.get((condition, controller), [])
            if not runs:
                continue
            success = 100.0 * sum(r["outcome"] == "success" for r in runs) / len(runs)
            failures = sum(r["outcome"] != "success" for r in runs)
            km = sum(r["distance_m"] for r in runs) / 1000.0
            kept = [r for r in runs if r["outcome"] not in LANE_KEEPING_FAILURES]
            paper = PUBLISHED[(condition, controller)]
            outcomes = Counter(r["outcome"] for r in runs)
            counted = Counter(r["paper_outcome"] for r in runs)
            lines.append(
                f"| {condition} | {controller} | {success:.1f} ({paper[0]:.1f}) "
                f"| {failures / km:.2f} ({paper[1]:.2f}) "
                f"| {_mean_std([r['min_ttc_s'] for r in kept])} ({paper[2]:.2f}) "
                f"| {_mean_std([r['min_clearance_m'] for r in runs])} "
                f"| {_mean_std([r['mean_abs_lateral_offset_m'] for r in runs])} "
                f"| {dict(outcomes)} ({dict(counted)}) |"
            )
    return "\n".join(lines)


def main() -> None:
    """Run the group and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS))
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--lead-efficiency", type=float, default=0.95, help="share of mu g the lead reaches"
    )
    parser.add_argument(
        "--lead-brake-mps2", type=float, default=6.0, help="the lead's commanded hard brake"
    )
    parser.add_argument(
        "--context",
        default="oracle",
        choices=sorted(BACKENDS),
        help="the context backend (default oracle: the physics with perfect perception)",
    )
    args = parser.parse_args()
    tasks = [
        (
            controller,
            town,
            condition,
            speed,
            seed,
            args.lead_efficiency,
            args.lead_brake_mps2,
            args.context,
        )
        for controller in args.controllers
        for condition in CONDITIONS
        for town, speeds in TOWN_SPEEDS_KPH.items()
        for speed in speeds
        for seed in args.seeds
    ]
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        summaries = list(pool.map(run_one, tasks, chunksize=1))
    elapsed = time.perf_counter() - start
    if args.out is not None:
        args.out.write_text(json.dumps(summaries, indent=1, default=str) + "\n")
    print(table(summaries))
    print(f"\n{len(summaries)} runs in {elapsed / 60:.1f} min with {args.workers} workers")


if __name__ == "__main__":
    main()
