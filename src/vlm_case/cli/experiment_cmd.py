"""``vlm-case experiment run|tables|figures|compare``: sweeps into a result store, and what it
shows."""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from vlm_case.cli.options import CONTEXT, SOLVER, Choice
from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig
from vlm_case.control.mpc.config import SolverKind
from vlm_case.control.registry import CONTROLLERS
from vlm_case.experiments.executors import LOCAL, ExecutorKind, check_executor
from vlm_case.experiments.runs import RunSpec, plan_group, plan_user_scenarios
from vlm_case.experiments.store import ResultStore
from vlm_case.outputs import output_folder
from vlm_case.scenarios.paper import PAPER_SEEDS, Group
from vlm_case.validation import InvalidInputError


def controllers_list(text: str) -> tuple[str, ...]:
    """argparse type: comma-separated controller names, or ``all``."""
    if text.strip() == "all":
        return tuple(CONTROLLERS)
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in CONTROLLERS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown controller(s) {', '.join(unknown) or '(none)'}; known: "
            f"{', '.join(CONTROLLERS)}, or all"
        )
    return names


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """The options the paper's sweeping commands share (run, reproduce)."""
    CONTEXT.add(parser)
    add_executor_arguments(parser)


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a sweep runs: executor, workers, Ray address, progress bar."""
    parser.add_argument(
        "--executor",
        type=ExecutorKind,
        default=ExecutorKind.LOCAL,
        choices=list(ExecutorKind),
        help="local processes (default) or Ray (the ray extra)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes or Ray CPUs (default: this machine's cores)",
    )
    parser.add_argument(
        "--address", default=None, help="a Ray cluster to join (e.g. auto, or HOST:PORT)"
    )
    parser.add_argument(
        "--no-progress", action="store_true", help="no progress bar (none off a terminal)"
    )


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``experiment`` command group."""
    experiment = subparsers.add_parser(
        "experiment", help="sweep scenarios x controllers x seeds into a result store"
    )
    actions = experiment.add_subparsers(dest="experiment_command", required=True, metavar="ACTION")
    run = actions.add_parser("run", help="run what the store lacks of a sweep, store each run")
    run.add_argument(
        "--group",
        type=Group,
        default=None,
        choices=list(Group),
        help="the paper's scenarios: a group (with its controllers) or all of Tables 2-5",
    )
    run.add_argument(
        "--scenarios", type=Path, default=None, metavar="FILE", help="user scenarios (YAML)"
    )
    run.add_argument(
        "--controllers",
        type=controllers_list,
        default=None,
        metavar="LIST",
        help="comma-separated controllers, or all (default: each group's, as in the paper)",
    )
    run.add_argument(
        "--seeds", type=int, nargs="+", default=list(PAPER_SEEDS), help="default 0 1 2"
    )
    SOLVER.add(run)
    run.add_argument("--store", type=Path, required=True, metavar="DIR")
    add_sweep_arguments(run)
    add_json_flag(run)
    run.set_defaults(handler=run_command)
    register_readers(actions)


def sweep_config(config: VlmCaseConfig, context: str | None, solver: str | None) -> VlmCaseConfig:
    """``config`` with a sweep's context backend and MPC solver, where given."""
    if context is not None:
        config = replace(config, context=replace(config.context, backend=context))
    if solver is not None:
        mpc = replace(config.controller.mpc, solver=SolverKind(solver))
        config = replace(config, controller=replace(config.controller, mpc=mpc))
    return config


def sweep_text(summary: object, runs: int) -> str:
    """One paragraph on a finished sweep."""
    from vlm_case.experiments.sweep import SweepSummary

    assert isinstance(summary, SweepSummary)
    lines = [
        f"{runs} runs planned: {summary.skipped} already stored, {summary.executed} run now "
        f"({summary.unsuccessful} not successful), {len(summary.errors)} raised an error; "
        f"{summary.wall_s:.1f} s wall, {summary.run_wall_s:.1f} s of run time",
        f"  store: {summary.store}",
    ]
    if set(summary.nodes) - {LOCAL}:  # a Ray sweep (the local pool is one place)
        spread = ", ".join(f"{count} on {node}" for node, count in sorted(summary.nodes.items()))
        lines.insert(1, f"  runs per node: {spread}")
    if summary.repaired:
        lines.insert(
            1,
            f"  {summary.repaired} of the runs now were stored before but their log was lost "
            "(missing, or not the one recorded): run again, their records replaced",
        )
    for failure in summary.errors[:5]:
        lines.append(f"  error in run {failure.key}: {failure.error}")
    return "\n".join(lines)


def run_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Plan the sweep, run what the store lacks, report."""
    from vlm_case.experiments.sweep import run_sweep
    from vlm_case.scenarios.scenario_file import load_scenarios

    if args.group is None and args.scenarios is None:
        raise InvalidInputError("give --group, --scenarios FILE, or both")
    check_executor(args.executor, args.workers, args.address)
    resolved = sweep_config(config, args.context, args.solver)
    seeds = tuple(args.seeds)
    runs: list[RunSpec] = []
    if args.group is not None:
        runs += plan_group(args.group, args.controllers, seeds, resolved)
    if args.scenarios is not None:
        runs += plan_user_scenarios(
            load_scenarios(args.scenarios), args.controllers, seeds, resolved
        )
    summary = run_sweep(
        runs,
        args.store,
        executor=args.executor,
        workers=args.workers,
        address=args.address,
        progress=False if args.no_progress else None,
    )
    data = {
        "store": str(summary.store),
        "planned": summary.planned,
        "skipped": summary.skipped,
        "executed": summary.executed,
        "repaired": summary.repaired,
        "unsuccessful": summary.unsuccessful,
        "errors": [{"key": e.key, "error": e.error} for e in summary.errors],
        "wall_s": summary.wall_s,
        "run_wall_s": summary.run_wall_s,
        "nodes": summary.nodes,
    }
    return CommandResult(
        text=sweep_text(summary, summary.planned), data=data, exit_code=1 if summary.errors else 0
    )


def select_records(store: ResultStore, context: str | None) -> list[dict[str, Any]]:
    """The store's runs of this results version (of one context backend), one per run.

    Raises:
        InvalidInputError: the store mixes variants of a run (several backends, solvers or
            configurations) that the tables cannot tell apart.
    """
    from vlm_case.experiments.runs import RESULTS_VERSION

    records = [
        r
        for r in store.records()
        if r["results_version"] == RESULTS_VERSION
        and (context is None or r["context_backend"] == context)
    ]
    seen: dict[tuple[object, ...], int] = {}
    for record in records:
        run = (record["scenario_id"], record["controller"], record["seed"])
        seen[run] = seen.get(run, 0) + 1
    mixed = [run for run, n in seen.items() if n > 1]
    if mixed:
        backends = sorted({str(r["context_backend"]) for r in records})
        raise InvalidInputError(
            f"{store.path}: {len(mixed)} run(s) stored in several variants (e.g. "
            f"{'/'.join(map(str, mixed[0]))}; context backends {', '.join(backends)}); "
            "choose one with --context, or tabulate a store of one sweep"
        )
    return records


def tables_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Write Tables 2-5 (alone and beside the paper) from a store."""
    from vlm_case.analysis.tables import to_markdown, write_tables

    del config
    out = output_folder(args.out, "tables folder")
    with ResultStore(args.store, read_only=True) as store:
        records = select_records(store, args.context)
    tables = write_tables(records, out)
    text = "\n".join(to_markdown(table, beside=True) for table in tables)
    return CommandResult(
        text=(text or "no runs of Tables 2-5 in the store\n") + f"written to {args.out}",
        data={
            "out": str(args.out),
            "tables": [t.spec.name for t in tables],
            "differences": {t.spec.name: t.differences for t in tables},
            "runs": len(records),
        },
    )


def figures_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Draw Figures 5-8 from a store."""
    from vlm_case.analysis.figures import write_figures

    out = output_folder(args.out, "figures folder")
    with ResultStore(args.store, read_only=True) as store:
        records = select_records(store, args.context)
        figures = write_figures(store, records, out, config.vehicle.width_m)
    files = [str(p) for paths in figures.values() for p in paths]
    missing = [name for name, paths in figures.items() if not paths]
    text = "\n".join(files) + (f"\nno runs for: {', '.join(missing)}" if missing else "")
    return CommandResult(text=text, data={"files": files, "missing": missing})


def register_readers(actions: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """``experiment tables`` and ``experiment figures``."""
    for name, handler, what in (
        ("tables", tables_command, "Tables 2-5 as CSV, Markdown, LaTeX, beside the paper"),
        ("figures", figures_command, "Figures 5-8 as PNG and PDF"),
    ):
        parser = actions.add_parser(name, help=f"{what}, from a store")
        parser.add_argument("--store", type=Path, required=True, metavar="DIR")
        parser.add_argument("--out", type=Path, required=True, metavar="DIR")
        Choice("--context", CONTEXT.choices, "only the runs of this context backend").add(parser)
        add_json_flag(parser)
        parser.set_defaults(handler=handler)
    compare = actions.add_parser(
        "compare", help="two stores of the same runs: changed outcomes, metric shifts"
    )
    compare.add_argument("--before", type=Path, required=True, metavar="STORE")
    compare.add_argument("--after", type=Path, required=True, metavar="STORE")
    add_json_flag(compare)
    compare.set_defaults(handler=compare_command)


def compare_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Match two stores' runs by what they are and list what differs."""
    from vlm_case.analysis.compare import by_run, compare_records, comparison_text

    del config
    stores = []
    for path in (args.before, args.after):
        with ResultStore(path, read_only=True) as store:
            stores.append(by_run(store.records(), str(path)))
    comparison = compare_records(*stores)
    return CommandResult(
        text=comparison_text(comparison, str(args.before), str(args.after)),
        data=comparison.to_json(),
    )
