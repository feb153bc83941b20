"""``vlm-case study perception|transitions|friction``: studies beyond the paper, into a
store and a REPORT section."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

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
    _add_study_arguments(perception, "six runs (Town03, snow, 40 km/h)", default_seeds=[0])
    perception.set_defaults(handler=perception_command)
    transitions = actions.add_parser(
        "transitions",
        help="CASE-MPC where the road turns to snow (or dry) before a curve, by context source",
    )
    _add_study_arguments(
        transitions, "two runs per seed (Town03, snow 50 m before the curve)", [0, 1, 2]
    )
    transitions.set_defaults(handler=transitions_command)
    friction = actions.add_parser(
        "friction",
        help="CASE-MPC with and without the friction estimate where the camera is wrong",
    )
    _add_study_arguments(friction, "three runs per seed (Town03)", [0, 1, 2])
    friction.set_defaults(handler=friction_command)


def _add_study_arguments(
    parser: argparse.ArgumentParser, quick_help: str, default_seeds: list[int]
) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--quick", action="store_true", help=f"{quick_help}, for a smoke test")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=default_seeds,
        help=f"default {' '.join(map(str, default_seeds))}",
    )
    parser.add_argument(
        "--report",
        type=Path,
        default=None,
        metavar="FILE",
        help="the REPORT.md to put the study's section in (default DIR/REPORT.md)",
    )
    add_executor_arguments(parser)
    add_json_flag(parser)


def _study_options(args: argparse.Namespace) -> dict[str, object]:
    """The arguments both studies take, checked."""
    from vlm_case.validation import InvalidInputError

    check_executor(args.executor, args.workers, args.address)
    if any(seed < 0 for seed in args.seeds):
        raise InvalidInputError("--seeds: must be >= 0")
    return {
        "seeds": tuple(args.seeds),
        "quick": args.quick,
        "executor": args.executor,
        "workers": args.workers,
        "address": args.address,
        "progress": False if args.no_progress else None,
        "report": args.report,
    }


def _study_result(
    result: Any, case_lines: list[str], cases: list[Any], key: str = "cases"
) -> CommandResult:
    """A study's summary: its runs, one line per case, the files (exit 1 on run errors);
    ``cases`` go into the JSON under ``key``."""
    sweep = result.sweep
    lines = [
        f"{result.runs} runs ({sweep.executed} run now, {sweep.skipped} from the store, "
        f"{len(sweep.errors)} errors) in {result.wall_s:.1f} s",
        *case_lines,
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
            key: cases,
        },
        exit_code=1 if sweep.errors else 0,
    )


def perception_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run the perception-error study (a rerun resumes from DIR/store)."""
    from vlm_case.experiments.studies.perception_output import run_perception_study

    result = run_perception_study(args.out, config, **_study_options(args))  # type: ignore[arg-type]
    lines = [
        f"{t.mode}, {t.scenario_set}, safeguard {'on' if t.safeguard else 'off'}: no "
        f"failure down to {'-' if t.holds_to is None else f'{100 * t.holds_to:g} %'}"
        for t in result.tolerances
    ]
    tolerances = [
        {
            "error_mode": str(t.mode),
            "scenario_set": t.scenario_set,
            "safeguard": t.safeguard,
            "holds_to": t.holds_to,
            "first_failure": t.first_failure,
        }
        for t in result.tolerances
    ]
    return _study_result(result, lines, tolerances, "tolerances")


def transitions_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run the surface-transition study (a rerun resumes from DIR/store)."""
    from vlm_case.experiments.studies.transitions_output import run_transition_study

    result = run_transition_study(args.out, config, **_study_options(args))  # type: ignore[arg-type]
    lines = [
        f"{r.transition.scenario_id} {r.arm}: {r.successes}/{r.runs} success, "
        f"{r.means['speed_at_peak_kph']:.1f} km/h at the sharpest point "
        f"(limit {r.means['curve_limit_kph']:.1f})"
        for r in result.results
    ]
    return _study_result(result, lines, [r.row() for r in result.results])


def friction_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run the friction-estimate study (a rerun resumes from DIR/store)."""
    from vlm_case.experiments.studies.friction_output import run_friction_study

    result = run_friction_study(args.out, config, **_study_options(args))  # type: ignore[arg-type]
    lines = [
        f"{r.case}, {r.group}, {r.arm}: {r.successes}/{r.runs} success" for r in result.results
    ]
    return _study_result(result, lines, [r.row() for r in result.results])
