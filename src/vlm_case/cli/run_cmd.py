"""``vlm-case run`` (one closed-loop run) and ``vlm-case plot`` (draw a stored run)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from vlm_case.cli.options import CONTEXT, CONTROLLER, SAFEGUARD, SOLVER
from vlm_case.cli.output import CommandResult, add_json_flag, finite_float
from vlm_case.config import VlmCaseConfig
from vlm_case.control.config import MPC_CONTROLLERS
from vlm_case.control.mpc.config import SolverKind
from vlm_case.outputs import new_file, output_path, write_file
from vlm_case.scenarios.catalogue import paper_scenario
from vlm_case.scenarios.paper import CONDITIONS
from vlm_case.sim.route import TOWNS, load_route, load_route_csv
from vlm_case.validation import InvalidInputError, check_seeds


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``run`` and ``plot`` commands."""
    run = subparsers.add_parser("run", help="drive one scenario in the closed loop")
    run.add_argument("--town", required=True, choices=sorted(TOWNS))
    run.add_argument(
        "--scenario", required=True, metavar="ID", help=f"condition id: {', '.join(CONDITIONS)}"
    )
    run.add_argument(
        "--speed-kph", type=finite_float, required=True, help="ego target (N) or lead speed (L, C)"
    )
    for option in (CONTROLLER, SOLVER, CONTEXT, SAFEGUARD):
        option.add(run)
    run.add_argument(
        "--realtime",
        action="store_true",
        default=None,
        help="run on the wall clock, the loop paced in real time (as on a vehicle)",
    )
    run.add_argument("--seed", type=int, default=0)
    run.add_argument(
        "--route-csv",
        type=Path,
        default=None,
        metavar="CSV",
        help="drive this route (from `vlm-case route`) instead of the town's",
    )
    run.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="DIR",
        help="new directory for log.parquet, summary.json, config.yaml",
    )
    run.add_argument(
        "--overwrite", action="store_true", help="replace an existing run directory at --out"
    )
    run.add_argument(
        "--video",
        nargs="?",
        const="auto",
        default=None,
        metavar="FILE",
        help="also write the front camera with overlays beside a bird's-eye view (.mp4 with "
        "ffmpeg, else .gif; default DIR/video.mp4 or DIR/video.gif)",
    )
    add_json_flag(run)
    run.set_defaults(handler=run_command)

    plot = subparsers.add_parser("plot", help="draw a stored run to PNG")
    plot.add_argument("directory", type=Path, metavar="DIR")
    plot.add_argument(
        "--out", type=Path, default=None, metavar="PNG", help="image path (default DIR/run.png)"
    )
    plot.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_json_flag(plot)
    plot.set_defaults(handler=plot_command)


def with_choices(config: VlmCaseConfig, args: argparse.Namespace) -> VlmCaseConfig:
    """``config`` with the command line's choices (each one left unset keeps the file's).

    Raises:
        InvalidInputError: a solver is asked of a controller that has none.
    """
    section = config.controller
    if args.controller is not None:
        section = replace(section, name=args.controller)
    if args.solver is not None:
        if section.name not in MPC_CONTROLLERS:
            raise InvalidInputError(f"--solver: {section.name} has no solver to choose")
        section = replace(section, mpc=replace(section.mpc, solver=SolverKind(args.solver)))
    context = config.context
    if args.context is not None:
        context = replace(context, backend=args.context)
    if args.safeguard is not None:
        guard = replace(context.safeguard, enabled=args.safeguard == "on")
        context = replace(context, safeguard=guard)
    if args.realtime:
        context = replace(context, realtime=True)
    return replace(config, controller=section, context=context)


def run_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run one episode and store it (the folder appears whole, or not at all)."""
    check_seeds("--seed", (args.seed,))
    from vlm_case.episode.compose import compose_run  # loads the simulator
    from vlm_case.episode.storage import run_directory, write_run_files

    resolved = with_choices(config, args)
    scenario = paper_scenario(args.town, args.scenario, args.speed_kph, resolved.road)
    route = load_route(scenario.town) if args.route_csv is None else load_route_csv(args.route_csv)
    video = None
    with run_directory(args.out, overwrite=args.overwrite) as staging:
        result = compose_run(resolved, scenario, seed=args.seed, route=route).drive()
        write_run_files(result, staging)
        summary = result.summary()
        if args.video is not None:
            from vlm_case.episode.video import find_ffmpeg, write_video

            if args.video == "auto":
                name = "video.mp4" if find_ffmpeg() else "video.gif"
                written, video = staging / name, args.out / name
            else:
                written = video = Path(args.video)
            write_video(route, result.log, summary, written, resolved.envelope, seed=args.seed)
    metrics = result.metrics
    solver = f", {result.solver}" if result.solver else ""
    context = resolved.context
    guard = "safeguard on" if context.safeguard.enabled else "safeguard off"
    text = (
        f"{summary['scenario_id']} with {summary['controller']}{solver}, context "
        f"{context.backend} ({guard}{', real time' if context.realtime else ''}), "
        f"seed {args.seed}: "
        f"{summary['outcome']} - {result.reason}\n"
        f"  distance {metrics.distance_m:.0f} m in {metrics.duration_s:.1f} s, mean speed "
        f"{3.6 * metrics.mean_speed_mps:.1f} km/h, min clearance {metrics.min_clearance_m:.3f} m\n"
        f"  written to {args.out}" + (f" (video {video})" if video is not None else "")
    )
    data = {**summary, "out": str(args.out), "video": None if video is None else str(video)}
    return CommandResult(text=text, data=data)


def plot_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Draw a stored run."""
    from vlm_case.analysis.plot import plot_run  # loads matplotlib
    from vlm_case.episode.storage import PLOT_FILE, read_run

    del config
    if args.out is None:  # the run folder's own plot, drawn again
        out = output_path(args.directory / PLOT_FILE, "plot")
    else:
        out = new_file(args.out, "plot", overwrite=args.overwrite)
    run = read_run(args.directory)
    write_file(out, lambda staged: plot_run(run, staged), "plot")
    return CommandResult(text=f"wrote {out}", data={"png": str(out)})
