"""The report's comparison with the paper: its findings beside our runs, and the cells that
differ, grouped by the reason that bears on them.

The reasons are statements about the model (what our simulator and controllers do, and what
the paper leaves unpublished), attached by rule to the cells that differ: a failure mode
seen in our runs picks its reason, never a tuned parameter. The evidence of each section
(outcome counts, values) comes from the store.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from vlm_case.analysis.aggregate import LANE_KEEPING_FAILURES, by_cell
from vlm_case.analysis.tables import CONDITION_LABELS, Table, TableRow
from vlm_case.scenarios.paper import CLAIMS, CONTROLLER_LABELS, Claim, ClaimKind

REASONS: dict[str, str] = {
    "longitudinal": (
        "Failures here end behind the lead (collision or a stop inside the minimum gap). Our "
        "lead commands a 6 m/s^2 hard brake and achieves it only as far as 0.95 mu g "
        "of the road under it allows, like an ABS-braked car; the paper says only that its "
        "CARLA lead 'brakes hard to a stop', and CARLA's achieved deceleration is unpublished. "
        "A controller that keeps no context-aware gap (Base MPC: none; Fixed-Envelope: the "
        "dry-road gap on every surface; VLM-MPC: a headway, braking at most 3 m/s^2) then "
        "has less room than the lead's stop needs. How hard the lead stops decides these "
        "cells: `python scripts/lead_braking_group.py --out DIR --lead-efficiency 0.7` (or "
        "`--lead-brake-mps2 3.5`) shows the sensitivity."
    ),
    "lateral": (
        "Failures here leave the lane or lose heading. They are decided by our plant's tyres "
        "(magic formula with a friction ellipse, no ABS) on the true friction, where "
        "the paper's are CARLA's vehicle physics. Some cells sit on the physical edge: on snow "
        "Town04 at 70 km/h needs 98.5 % of mu g on its 195.5 m arc and Town03 at 40 km/h 101 % "
        'on its 61.9 m arc (docs/design.md, "What a prototype of the loop taught"), so '
        "whether a non-adaptive controller survives the "
        "lowest speed can go either way."
    ),
    "better": (
        "The paper reports more failures in these cells than our runs show. Our plant and "
        "our lead are not CARLA's, and where the paper's failures are few (one run of 18 is "
        "5.6 %) a different draw of seeds alone can remove them; the outcome counts below are "
        "ours."
    ),
    "ttc": (
        "Minimum TTC depends on the gap kept when the lead brakes and on how hard the lead "
        "stops. Ours brakes at up to 6 m/s^2 (on dry, 0.95 mu g = 7.5 m/s^2 would allow it), "
        "and the envelope's RSS gap and the MPC's spacing are ours (docs/design.md), the "
        "paper's unpublished weights replaced by ours; a harsher or softer lead moves every TTC."
    ),
    "lateral_metrics": (
        "Clearance and lateral error come from our lane-keeping weight (20) on a "
        "kinematic prediction model over a dynamic plant; the paper's MPC weights and CARLA's "
        "vehicle are not published, so lane keeping of a few centimetres differs."
    ),
    "speed": (
        "Mean speed over successful runs depends on which runs succeed and on how the "
        "controller slows for curves: ours uses the friction-limited curve-speed profile "
        "(beta 0.8) and the cornering penalty (eta 0.7), the paper's values are "
        "unpublished."
    ),
    "gap": (
        "The following gap is the MPC's desired spacing d_h + tau_h v + Delta_lon(v, o_f) "
        "with our d_h and tau_h, fitted with the margin to the paper's gaps (docs/design.md); "
        "VLM-MPC's comes from its context table's "
        "headway. The paper's spacing parameters are unpublished, and its mean gap includes the "
        "closing from the 30 m start as ours does (the converged gap is printed beside it)."
    ),
}


REASON_TITLES: dict[str, str] = {
    "longitudinal": "Failures behind the lead: how hard the lead stops",
    "lateral": "Lateral failures: the tyres and the physical edge",
    "better": "Where our runs succeed more often than the paper's",
    "ttc": "Minimum TTC: the gap kept and the lead's deceleration",
    "lateral_metrics": "Lane keeping: clearance and lateral error",
    "speed": "Mean speed without a lead",
    "gap": "The following gap",
}


def outcomes_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{name.replace('_', ' ')} {n}" for name, n in sorted(counts.items()))


def _reasons(row: TableRow, table: Table, outcomes: dict[str, int]) -> list[str]:
    """Which reasons bear on a row's marked cells."""
    picked: list[str] = []
    for metric, ours, paper, differs in zip(
        table.spec.metrics, row.ours, row.paper, row.differs, strict=True
    ):
        if not differs:
            continue
        if metric.kind in ("rate", "per_km"):
            failed = {k: v for k, v in outcomes.items() if k != "success"}
            worse = (ours.mean < paper.mean) if metric.kind == "rate" else ours.mean > paper.mean
            if not worse:
                picked.append("better")
            elif any(k in LANE_KEEPING_FAILURES for k in failed):
                picked.append("lateral")
            if worse and any(k not in LANE_KEEPING_FAILURES for k in failed):
                picked.append("longitudinal")
        elif metric.header.startswith("Min TTC"):
            picked.append("ttc")
        elif metric.header.startswith(("Min clearance", "Mean |e_y|")):
            departed = any(k in LANE_KEEPING_FAILURES for k in outcomes)
            picked.append("lateral" if departed else "lateral_metrics")
        elif metric.header.startswith("Mean speed"):
            picked.append("speed")
        elif "gap" in metric.header.lower():
            picked.append("gap")
    return list(dict.fromkeys(picked))


def disagreement_sections(tables: list[Table], records: list[dict[str, Any]]) -> str:
    """A section per reason, listing the cells it bears on with our runs' evidence."""
    cells = by_cell(records)
    by_reason: dict[str, list[str]] = {reason: [] for reason in REASONS}
    for table in tables:
        for row in table.rows:
            if not any(row.differs):
                continue
            cell = cells[(row.condition, row.controller)]
            what = "; ".join(
                f"{metric.header} {metric.text(ours)} (paper {metric.text(paper)})"
                for metric, ours, paper, differs in zip(
                    table.spec.metrics, row.ours, row.paper, row.differs, strict=True
                )
                if differs
            )
            line = (
                f"- {table.spec.title.split(':')[0]}, "
                f"{CONDITION_LABELS.get(row.condition, row.condition)}, "
                f"{CONTROLLER_LABELS.get(row.controller, row.controller)}: {what}. Our "
                f"{row.runs} runs: {outcomes_text(cell.paper_outcomes)}."
            )
            for reason in _reasons(row, table, cell.outcomes):
                by_reason[reason].append(line)
    lines: list[str] = []
    for reason, entries in by_reason.items():
        if not entries:
            continue
        lines += [f"### {REASON_TITLES[reason]}", "", REASONS[reason], "", *entries, ""]
    return "\n".join(lines) if lines else "Every cell agrees with the paper within its spread.\n"


def _claim_runs(records: list[dict[str, Any]], claim: Claim) -> list[dict[str, Any]]:
    """The records a claim is about (its controllers and conditions; empty: any)."""
    return [
        r
        for r in records
        if (not claim.controllers or r["controller"] in claim.controllers)
        and (not claim.conditions or r["condition"] in claim.conditions)
    ]


def _claim_result(records: list[dict[str, Any]], claim: Claim) -> str:
    """What our runs show for one claim."""
    chosen = _claim_runs(records, claim)
    if claim.kind is ClaimKind.GAP_TREND:
        gaps = {
            condition: [
                float(r["mean_gap_m"])
                for r in chosen
                if r["condition"] == condition
                and r["outcome"] == "success"
                and r.get("mean_gap_m") is not None
            ]
            for condition in claim.conditions
        }
        if not all(gaps.values()):
            return "no runs in this report"
        return " -> ".join(f"{sum(v) / len(v):.1f} m" for v in gaps.values())
    if not chosen:
        return "no runs in this report"
    outcomes = Counter(str(r["outcome"]) for r in chosen)
    ours = f"{outcomes['success']}/{len(chosen)} succeed"
    failed = {k: v for k, v in outcomes.items() if k != "success"}
    if failed:
        ours += " (" + outcomes_text(failed) + ")"
    return ours


def claims_section(records: list[dict[str, Any]]) -> str:
    """The paper's findings (:data:`vlm_case.scenarios.paper.CLAIMS`), each beside what our
    runs show (claims without runs say so)."""
    rows = [(claim.finding, claim.published, _claim_result(records, claim)) for claim in CLAIMS]
    lines = ["| The paper finds | The paper | Our runs |", "| --- | --- | --- |"]
    lines += [f"| {claim} | {paper} | {ours} |" for claim, paper, ours in rows]
    return "\n".join(lines) + "\n"
