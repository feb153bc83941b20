"""``vlm-case reproduce``: the paper's closed-loop evidence, tables, figures and REPORT.md."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from vlm_case.cli.experiment_cmd import add_sweep_arguments, sweep_config
from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig
from vlm_case.experiments.executors import check_executor


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``reproduce`` command."""
    parser = subparsers.add_parser(
        "reproduce",
        help="every run behind the paper's tables, the tables, figures and REPORT.md",
    )
    parser.add_argument(
        "--quick", action="store_true", help="a representative subset (minutes on 2 cores)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("reproduce"), metavar="DIR", help="default ./reproduce"
    )
    add_sweep_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(handler=reproduce_command)


def reproduce_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run, tabulate, draw and report (a rerun resumes from DIR/store)."""
    from vlm_case.analysis.reproduce import reproduce

    check_executor(args.executor, args.workers, args.address)
    resolved = sweep_config(config, args.context, None)
    result = reproduce(
        args.out,
        resolved,
        quick=args.quick,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        progress=False if args.no_progress else None,
        command=shlex.join(["vlm-case", *sys.argv[1:]]),
    )
    differences = {t.spec.name: t.differences for t in result.tables}
    sweep = result.sweep
    text = (
        f"{result.runs} runs ({sweep.executed} run now, {sweep.skipped} from the store, "
        f"{len(sweep.errors)} errors) in {result.wall_s:.1f} s; cells differing from the "
        f"paper: {', '.join(f'{k} {v}' for k, v in differences.items())}\n"
        f"report: {result.report}"
    )
    return CommandResult(
        text=text,
        data={
            "report": str(result.report),
            "runs": result.runs,
            "executed": sweep.executed,
            "skipped": sweep.skipped,
            "errors": len(sweep.errors),
            "wall_s": result.wall_s,
            "differences": differences,
        },
        exit_code=1 if sweep.errors else 0,
    )
