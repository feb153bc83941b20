"""``vlm-case study NAME``: the studies beyond the paper (one command per registered study),
each a sweep into its store and a REPORT section."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from vlm_case.cli.experiment_cmd import add_executor_arguments
from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import check_executor
from vlm_case.experiments.studies.protocol import StudyOptions, StudySpec, run_study
from vlm_case.experiments.studies.registry import STUDIES
from vlm_case.validation import check_seeds


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``study`` command group: a command per study of the registry."""
    group = subparsers.add_parser("study", help="studies beyond the paper")
    actions = group.add_subparsers(dest="study_command", required=True, metavar="STUDY")
    for spec in STUDIES.values():
        parser = actions.add_parser(spec.name, help=spec.help)
        _add_study_arguments(parser, spec)
        parser.set_defaults(handler=_handler(spec))


def _add_study_arguments(parser: argparse.ArgumentParser, spec: StudySpec) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--quick", action="store_true", help=f"{spec.quick_help}, for a smoke test")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(spec.default_seeds),
        help=f"default {' '.join(map(str, spec.default_seeds))}",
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


def _options(args: argparse.Namespace) -> StudyOptions:
    """The command line's options, checked."""
    check_executor(args.executor, args.workers, args.address)
    check_seeds("--seeds", args.seeds)
    return StudyOptions(
        seeds=tuple(args.seeds),
        quick=args.quick,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        progress=False if args.no_progress else None,
        report=args.report,
    )


def _handler(spec: StudySpec) -> Callable[[argparse.Namespace, VlmCaseConfig], CommandResult]:
    def handle(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
        """Run the study (a rerun resumes from DIR/store); its summary, exit 1 on run
        errors."""
        study = spec.study
        result = run_study(spec, args.out, config, _options(args))
        sweep = result.sweep
        key, cases = study.cli_cases(result.findings)
        lines = [
            f"{result.runs} runs ({sweep.executed} run now, {sweep.skipped} from the store, "
            f"{len(sweep.errors)} errors) in {result.wall_s:.1f} s",
            *study.cli_lines(result.findings),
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

    return handle
