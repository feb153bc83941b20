"""``vlm-case bench mpc``: solver timing on a recorded closed-loop episode."""

from __future__ import annotations

import argparse

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``bench`` command group."""
    bench = subparsers.add_parser("bench", help="benchmarks")
    targets = bench.add_subparsers(dest="bench_target", required=True, metavar="TARGET")
    mpc = targets.add_parser(
        "mpc", help="replay a snow lead-braking episode through every MPC solver mode"
    )
    add_json_flag(mpc)
    mpc.set_defaults(handler=bench_mpc)


def bench_mpc(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Time every solver mode on the same recorded observations."""
    from vlm_case.experiments.bench import benchmark_solvers  # loads CasADi, runs a minute

    del args
    report = benchmark_solvers(config)
    lines = [
        f"{report['episode']} on {report['machine']}",
        f"{'solver':8s}{'steps':>6s}{'median':>9s}{'p95':>8s}{'p99':>8s}{'max':>8s} ms"
        f"{'iter med':>10s}{'max':>5s}{'fallb.':>7s}{'max|da|':>9s}{'max|dd|':>9s}"
        f"{'med/ipopt':>11s}{'p99/ipopt':>10s}",
    ]
    ratios = report["ratios_to_ipopt"]
    for row in report["solvers"]:
        lines.append(
            f"{row['solver']:8s}{row['steps']:6d}{row['median_ms']:9.2f}{row['p95_ms']:8.2f}"
            f"{row['p99_ms']:8.2f}{row['max_ms']:8.2f}   {row['median_iterations']:8.0f}"
            f"{row['max_iterations']:5d}{row['fallbacks']:7d}{row['max_accel_diff_mps2']:9.3f}"
            f"{row['max_steer_diff_rad']:9.4f}{ratios[row['solver']]['median']:11.2f}"
            f"{ratios[row['solver']]['p99']:10.2f}"
        )
    lines.append("(differences are from the IPOPT reference's actions on the same observations;")
    worst = max(row["max_accel_diff_both_solved_mps2"] for row in report["solvers"])
    lines.append(f" where neither fell back, the largest |da| is {worst:.4f} m/s^2)")
    if not all(row["compiled"] for row in report["solvers"]):
        lines.append("note: some modes ran interpreted (no C compiler); expect slower solves")
    return CommandResult(text="\n".join(lines), data=report)
