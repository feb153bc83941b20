"""``vlm-case run`` (one closed-loop run) and ``vlm-case plot`` (draw a stored run)."""

from __future__ import annotations

import argparse
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag, finite_float
from vlm_case.config import VlmCaseConfig
from vlm_case.context.conditions import CONDITIONS
from vlm_case.loop.controllers import CONTROLLERS, SOLVERS, build_controller
from vlm_case.sim.route import TOWNS, load_route, load_route_csv
from vlm_case.sim.scenario import make_scenario
from vlm_case.validation import to_plain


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
    run.add_argument("--controller", default="pure-pursuit", choices=sorted(CONTROLLERS))
    run.add_argument(
        "--solver", default=None, choices=SOLVERS, help="the MPC's solver (default fatrop)"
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
        help="directory for log.parquet, summary.json, config.yaml",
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
    add_json_flag(plot)
    plot.set_defaults(handler=plot_command)


def run_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Run one episode and store it."""
    from vlm_case.loop.episode import LoopSetup, run_episode  # loads the simulator
    from vlm_case.loop.storage import write_run

    scenario = make_scenario(args.town, args.scenario, args.speed_kph, config.mapping)
    route = load_route(scenario.town) if args.route_csv is None else load_route_csv(args.route_csv)
    controller = build_controller(args.controller, route, config.episode, args.solver)
    setup = LoopSetup(config.episode, config.vehicle, config.envelope, config.mapping)
    result = run_episode(scenario, controller, seed=args.seed, setup=setup, route=route)
    write_run(result, args.out, to_plain(config))
    summary = result.summary()
    video = None
    if args.video is not None:
        from vlm_case.loop.video import find_ffmpeg, write_video

        if args.video == "auto":
            video = args.out / ("video.mp4" if find_ffmpeg() else "video.gif")
        else:
            video = Path(args.video)
        write_video(route, result.log, summary, video, config.envelope, seed=args.seed)
    metrics = result.metrics
    text = (
        f"{summary['scenario_id']} with {summary['controller']} (seed {args.seed}): "
        f"{summary['outcome']} - {result.reason}\n"
        f"  distance {metrics.distance_m:.0f} m in {metrics.duration_s:.1f} s, mean speed "
        f"{3.6 * metrics.mean_speed_mps:.1f} km/h, min clearance {metrics.min_clearance_m:.3f} m\n"
        f"  written to {args.out}" + (f" (video {video})" if video is not None else "")
    )
    data = {**summary, "out": str(args.out), "video": None if video is None else str(video)}
    return CommandResult(text=text, data=data)


def plot_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Draw a stored run."""
    from vlm_case.loop.plot import plot_run  # loads matplotlib
    from vlm_case.loop.storage import read_run

    del config
    run = read_run(args.directory)
    out = args.out if args.out is not None else args.directory / "run.png"
    plot_run(run, out)
    return CommandResult(text=f"wrote {out}", data={"png": str(out)})
