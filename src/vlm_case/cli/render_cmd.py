"""``vlm-case render``: one front-camera frame of a route under one of the paper's conditions."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag, finite_float
from vlm_case.config import VlmCaseConfig
from vlm_case.outputs import new_file, write_file
from vlm_case.user_files import load_yaml_mapping
from vlm_case.validation import InvalidInputError, check_seeds, to_plain

DEFAULT_LEAD_GAP_M = 30.0


def image_size(text: str) -> tuple[int, int]:
    """argparse type: ``WxH`` in pixels."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected WIDTHxHEIGHT, e.g. 1280x720"
        ) from None
    return width, height


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``render`` command."""
    parser = subparsers.add_parser("render", help="render one front-camera frame to a PNG")
    parser.add_argument("--town", default="town04", help="town03 or town04")
    parser.add_argument("--scenario", default="N1", help="condition id: N1-N3, L1-L5, C1-C3")
    parser.add_argument(
        "--s-m", type=finite_float, default=0.0, help="distance along the route from its start"
    )
    parser.add_argument("--lateral-offset-m", type=finite_float, default=0.0)
    parser.add_argument(
        "--lead-gap-m",
        type=finite_float,
        default=None,
        help=f"bumper gap to a lead vehicle (default {DEFAULT_LEAD_GAP_M:.0f} m in the L and C "
        "groups, none in N; 0 for none)",
    )
    parser.add_argument(
        "--conditions",
        type=Path,
        default=None,
        metavar="YAML",
        help="CARLA-style weather and lights instead of the scenario's: an optional preset "
        "(ClearNoon, HardRainNight, ..., or a condition id) and any WeatherParameters fields, "
        "snow, streetlights, vehicle_lights (off, low, high)",
    )
    parser.add_argument("--size", type=image_size, default=(1280, 720), metavar="WxH")
    parser.add_argument("--seed", type=int, default=0, help="nuisance factors and roadside")
    parser.add_argument("--out", type=Path, required=True, metavar="PNG")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_json_flag(parser)
    parser.set_defaults(handler=render_command)


def render_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Render the frame and write it."""
    check_seeds("--seed", (args.seed,))
    out = new_file(args.out, "image", overwrite=args.overwrite)
    import numpy as np
    from PIL import Image

    from vlm_case.scenarios.paper import get_condition
    from vlm_case.scenarios.scenario_file import conditions_from_mapping
    from vlm_case.sim.camera.appearance import appearance_for
    from vlm_case.sim.camera.renderer import Renderer
    from vlm_case.sim.camera.scene import TOWN_LAYOUTS, lead_centre_s_m
    from vlm_case.sim.camera.weather import labels_for
    from vlm_case.sim.route import load_route

    condition = get_condition(args.scenario)
    town = str(args.town).lower()
    if town not in TOWN_LAYOUTS:
        raise InvalidInputError(f"--town: {args.town!r} is not one of {', '.join(TOWN_LAYOUTS)}")
    route = load_route(town)
    s_m = route.route_start_s_m + args.s_m
    if not 0.0 <= args.s_m <= route.route_end_s_m - route.route_start_s_m:
        length = route.route_end_s_m - route.route_start_s_m
        raise InvalidInputError(f"--s-m: {args.s_m} is outside the route [0, {length:.1f}] m")
    gap = args.lead_gap_m
    if gap is None:
        gap = 0.0 if condition.condition_id.startswith("N") else DEFAULT_LEAD_GAP_M
    if gap < 0.0:
        raise InvalidInputError(f"--lead-gap-m: must be >= 0, got {gap}")
    lead_s_m = lead_centre_s_m(s_m, gap, config.vehicle.length_m) if gap > 0.0 else None
    conditions = condition.look
    if args.conditions is not None:
        conditions = conditions_from_mapping(load_yaml_mapping(args.conditions))
    appearance = appearance_for(conditions, np.random.default_rng(args.seed))
    width, height = args.size
    start = time.perf_counter()
    with Renderer(width, height) as renderer:
        frame = renderer.render(
            route,
            s_m,
            appearance,
            lateral_offset_m=args.lateral_offset_m,
            lead_s_m=lead_s_m,
            layout=TOWN_LAYOUTS[town],
            seed=args.seed,
        )
    elapsed = time.perf_counter() - start
    write_file(out, lambda staged: Image.fromarray(frame.image).save(staged), "image")
    labels = labels_for(conditions)
    return CommandResult(
        text=f"wrote {args.out} ({width}x{height}, {town} {condition.condition_id} at "
        f"{args.s_m:.0f} m): {labels.to_json_dict()}",
        data={
            "image": str(args.out),
            "town": town,
            "scenario": condition.condition_id,
            "s_m": args.s_m,
            "size": [width, height],
            "labels": labels.to_json_dict(),
            "conditions": to_plain(conditions),
            "seconds": elapsed,
        },
    )
