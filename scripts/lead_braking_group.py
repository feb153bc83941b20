"""How much of the lead-braking comparison rests on how hard the lead stops.

The paper's lead-braking group (C1-C3, both towns, three lead speeds) for the controllers of
its Tables 2 and 5, with the lead's commanded hard brake (``--lead-brake-mps2``, 6 m/s^2 in
the paper's runs) or the share of mu g it achieves (``--lead-efficiency``, 0.95) changed. The
runs go into ``DIR/store`` (a rerun resumes) and are printed as Tables 2 and 5 beside the
paper's published values, with each cell's outcomes as the paper counts them.

Run: ``python scripts/lead_braking_group.py --out DIR [--lead-efficiency 0.7]
[--lead-brake-mps2 3.5] [--seeds 0 1 2] [--workers 2] [--context oracle]``

Every run is an ordinary sweep run (:mod:`vlm_case.experiments`): the default configuration
with the chosen context backend, the paper's scenarios with only the lead changed.
"""

from __future__ import annotations

import argparse
from collections import Counter
from dataclasses import replace
from pathlib import Path

from vlm_case.analysis.tables import TABLES, build_table, to_markdown
from vlm_case.config import VlmCaseConfig
from vlm_case.context.config import BACKEND_NAMES
from vlm_case.experiments.runs import plan_runs
from vlm_case.experiments.store import ResultStore
from vlm_case.experiments.sweep import run_sweep
from vlm_case.scenarios.catalogue import ScenarioSpec, paper_catalogue
from vlm_case.scenarios.paper import GROUP_CONTROLLERS, Group
from vlm_case.sim.scenario import ScenarioGroup

CONTROLLERS = tuple(
    dict.fromkeys(GROUP_CONTROLLERS[Group.LEAD_BRAKING] + GROUP_CONTROLLERS[Group.ABLATION])
)
"""The controllers of Tables 2 and 5."""

LEAD_TABLES = ("table2_lead_brake", "table5_ablation")


def scenarios(efficiency: float, brake_mps2: float) -> list[ScenarioSpec]:
    """The lead-braking group with the lead braking as asked."""
    specs = []
    for spec in paper_catalogue((ScenarioGroup.LEAD_BRAKING,)):
        assert spec.lead is not None  # every lead-braking scenario has one
        lead = replace(spec.lead, friction_efficiency=efficiency, brake_mps2=brake_mps2)
        specs.append(replace(spec, lead=lead))
    return specs


def main() -> None:
    """Run the group into the store and print Tables 2 and 5."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--lead-efficiency", type=float, default=0.95, help="share of mu g the lead reaches"
    )
    parser.add_argument(
        "--lead-brake-mps2", type=float, default=6.0, help="the lead's commanded hard brake"
    )
    parser.add_argument(
        "--context",
        default="oracle",
        choices=sorted(BACKEND_NAMES),
        help="the context backend (default oracle: the physics with perfect perception)",
    )
    args = parser.parse_args()
    default = VlmCaseConfig()
    config = replace(default, context=replace(default.context, backend=args.context))
    specs = scenarios(args.lead_efficiency, args.lead_brake_mps2)
    runs = plan_runs(specs, CONTROLLERS, tuple(args.seeds), config)
    sweep = run_sweep(runs, args.out / "store", workers=args.workers)
    with ResultStore(args.out / "store", read_only=True) as store:
        records = store.records({run.key for run in runs})
    for spec in TABLES:
        if spec.name in LEAD_TABLES:
            print(to_markdown(build_table(spec, records), beside=True))
    counts: dict[tuple[str, str], Counter[str]] = {}
    for record in records:
        cell = (str(record["condition"]), str(record["controller"]))
        counts.setdefault(cell, Counter())[str(record["paper_outcome"])] += 1
    print("Outcomes as the paper counts them:\n")
    for (condition, controller), outcomes in sorted(counts.items()):
        print(f"- {condition} {controller}: {dict(outcomes)}")
    print(
        f"\n{len(runs)} runs ({sweep.executed} run now, {sweep.skipped} from the store) in "
        f"{sweep.wall_s / 60:.1f} min with {args.workers} workers"
    )


if __name__ == "__main__":
    main()
