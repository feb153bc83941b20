"""``vlm-case route``: sample a lane sequence of any OpenDRIVE map into a route CSV."""

from __future__ import annotations

import argparse
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag, finite_float
from vlm_case.config import VlmCaseConfig
from vlm_case.outputs import new_file, write_file
from vlm_case.sim.route import RouteError
from vlm_case.user_files import read_text_file


def _lanes(text: str) -> list[tuple[int, int]]:
    from vlm_case.sim.opendrive import parse_lane_sequence

    try:
        return parse_lane_sequence(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``route`` command."""
    parser = subparsers.add_parser(
        "route", help="build a route CSV from an OpenDRIVE map (needs the opendrive extra)"
    )
    parser.add_argument("--xodr", type=Path, required=True, metavar="FILE")
    parser.add_argument(
        "--lanes",
        type=_lanes,
        required=True,
        metavar="ROAD:LANE,...",
        help="lane sequence in driving order, junction connectors included",
    )
    parser.add_argument("--length-m", type=finite_float, required=True)
    parser.add_argument("--out", type=Path, required=True, metavar="CSV")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_json_flag(parser)
    parser.set_defaults(handler=route_command)


def route_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Sample the lane sequence and write the CSV."""
    from vlm_case.sim.opendrive import opendrive_samples  # needs carla
    from vlm_case.sim.route import route_from_samples, write_route_csv

    del config
    out = new_file(args.out, "route file", overwrite=args.overwrite)
    text = read_text_file(args.xodr, "OpenDRIVE file", RouteError)
    samples = opendrive_samples(text, args.xodr.stem, args.lanes, args.length_m)
    route = route_from_samples(args.out.stem, samples, run_up_m=0.0, extension_m=0.0)
    write_file(out, lambda staged: write_route_csv(samples, staged), "route file")
    tightest = 1.0 / max(float(abs(route.curvature_1pm).max()), 1e-12)
    return CommandResult(
        text=f"wrote {args.out}: {route.length_m:.1f} m, tightest radius {tightest:.1f} m",
        data={"csv": str(args.out), "length_m": route.length_m, "min_radius_m": tightest},
    )
