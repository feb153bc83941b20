"""``vlm-case study perception``: studies beyond the paper, into a store and a REPORT section."""

from __future__ import annotations

import argparse
from pathlib import Path

from vlm_case.cli.experiment_cmd import add_executor_arguments
from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import check_executor


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``study`` command group."""
    study = subparsers.add_parser("study", help="studies beyond the paper")
    actions = study.add_subparsers(dest="study_command", required=True, metavar="STUDY")
    perception = actions.add_parser(
        "perception",
        help="CASE-MPC's success against a surrogate VLM's accuracy, error mode and latency",
    )
    perception.add_argument("--out", type=Path, required=True, metavar="DIR")
    perception.add_argument(
        "--quick", action="store_true", help="six runs (Town03, snow, 40 km/h), for a smoke test"
    )
    perception.add_argument("--seeds", type=int, nargs="+", default=[0], help="default 0")
    perception.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="FILE",
        help="the REPORT.md to put the study's section in (default DIR/REPORT.md)",
    )
    add_executor_arguments(perception)
    add_json_flag(perception)
    perception.set_defaults(handler=perception_command)


def perception_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run the perception-error study (a rerun resumes from DIR/store)."""
    from vlm_case.experiments.studies.perception_output import run_perception_study
    from vlm_case.validation import InvalidInputError

    check_executor(args.executor, args.workers, args.address)
    if any(seed < 0 for seed in args.seeds):
        raise InvalidInputError("--seeds: must be >= 0")
    result = run_perception_study(
        args.out,
        config,
        seeds=tuple(args.seeds),
        quick=args.quick,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        progress=False if args.no_progress else None,
        report=args.report,
    )
    sweep = result.sweep
    lines = [
        f"{result.runs} runs ({sweep.executed} run now, {sweep.skipped} from the store, "
        f"{len(sweep.errors)} errors) in {result.wall_s:.1f} s",
        *(
            f"{t.mode}, {t.scenario_set}, safeguard {'on' if t.safeguard else 'off'}: no "
            f"failure down to {'-' if t.holds_to is None else f'{100 * t.holds_to:g} %'}"
            for t in result.tolerances
        ),
        f"report: {result.files[-1]}",
    ]
    return CommandResult(
        text="\n".join(lines),
        data={
            "runs": result.runs,
            "executed": sweep.executed,
            "skipped": sweep.skipped,
            "errors": len(sweep.errors),
            "wall_s": result.wall_s,
            "files": [str(path) for path in result.files],
            "tolerances": [
                {
                    "error_mode": str(t.mode),
                    "scenario_set": t.scenario_set,
                    "safeguard": t.safeguard,
                    "holds_to": t.holds_to,
                    "first_failure": t.first_failure,
                }
                for t in result.tolerances
            ],
        },
        exit_code=1 if sweep.errors else 0,
    )
