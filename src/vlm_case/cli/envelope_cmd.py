"""``vlm-case envelope``: evaluate U_safe at one state and action."""

from __future__ import annotations

import argparse
import math

from vlm_case.cli.output import CommandResult, add_json_flag, bounded_float, finite_float
from vlm_case.config import VlmCaseConfig
from vlm_case.envelope.envelope import DEFAULT_LANE_WIDTH_M, Action, LaneState, evaluate_envelope
from vlm_case.envelope.parameters import EnvelopeParameters
from vlm_case.validation import ConfigError, InvalidInputError

_FLAGS = {
    "friction_coeff": "--mu",
    "observability": "--o-f",
    "speed_mps": "--speed-mps",
    "gap_m": "--gap-m",
    "lead_speed_mps": "--lead-speed-mps",
    "lane_width_m": "--lane-width-m",
    "curvature_ahead_1pm": "--curvature-ahead-1pm",
    "steer_rad": "--steer-rad",
}


SPEED = bounded_float(150.0, "any road vehicle's speed in m/s")
ACCEL = bounded_float(100.0, "any road vehicle's acceleration in m/s^2")
DISTANCE = bounded_float(1e6, "any road distance in m")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``envelope`` command."""
    parser = subparsers.add_parser(
        "envelope", help="evaluate the safety envelope at one state and action"
    )
    required = parser.add_argument_group("state and context (required)")
    required.add_argument("--speed-mps", type=SPEED, required=True, help="ego speed v")
    required.add_argument(
        "--gap-m", type=DISTANCE, required=True, help="bumper-to-bumper gap s to the lead"
    )
    required.add_argument("--lead-speed-mps", type=SPEED, required=True, help="lead speed")
    required.add_argument("--mu", type=finite_float, required=True, help="friction coeff, (0, 1]")
    required.add_argument(
        "--o-f", type=finite_float, required=True, help="forward observability, [0, 1]"
    )
    parser.add_argument("--e-y-m", type=DISTANCE, default=0.0, help="lateral offset, + left")
    parser.add_argument("--e-psi-rad", type=finite_float, default=0.0, help="heading error")
    parser.add_argument("--accel-mps2", type=ACCEL, default=0.0, help="commanded a")
    parser.add_argument("--steer-rad", type=finite_float, default=0.0, help="front steer angle")
    parser.add_argument(
        "--lane-width-m", type=DISTANCE, default=DEFAULT_LANE_WIDTH_M, help="lane width w"
    )
    parser.add_argument(
        "--curvature-ahead-1pm",
        type=finite_float,
        default=0.0,
        help="largest |curvature| over the preview (shared-budget braking)",
    )
    add_json_flag(parser)
    parser.set_defaults(handler=run_envelope)


def _with_flag(error: ValueError) -> ValueError:
    """Rephrase a validation error with the command-line flag of the field it names."""
    message = str(error)
    field = message.split(":", 1)[0]
    flag = _FLAGS.get(field)
    if flag is None:
        return error
    return type(error)(f"{flag}{message[len(field) :]}")


def run_envelope(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Evaluate the envelope and report d_lon, margins and membership."""
    try:
        theta = EnvelopeParameters(friction_coeff=args.mu, observability=args.o_f)
        state = LaneState(
            lateral_offset_m=args.e_y_m,
            heading_error_rad=args.e_psi_rad,
            speed_mps=args.speed_mps,
            gap_m=args.gap_m,
            lead_speed_mps=args.lead_speed_mps,
            lane_width_m=args.lane_width_m,
            curvature_ahead_1pm=abs(args.curvature_ahead_1pm),
        )
        action = Action(accel_mps2=args.accel_mps2, steer_rad=args.steer_rad)
    except (ConfigError, InvalidInputError) as error:
        raise _with_flag(error) from None
    result = evaluate_envelope(state, action, theta, config.envelope).summary()
    data = {"mu": theta.friction_coeff, "o_f": theta.observability, **result}
    verdict = "inside" if result["in_envelope"] else "OUTSIDE"
    lines = [
        f"U_safe: {verdict} (friction {_ok(result['in_friction'])}, "
        f"longitudinal {_ok(result['in_lon'])}, lateral {_ok(result['in_lat'])})",
        f"  d_lon        {_num(result['d_lon_m']):>9} m   "
        f"(RSS {_num(result['rss_distance_m'])} + visibility "
        f"{_num(result['observability_margin_m'])} + standstill "
        f"{config.envelope.standstill_gap_m:g})",
        f"  gap margin   {_num(result['lon_margin_m']):>9} m   braking b = "
        f"{result['braking_mps2']:.2f} m/s^2",
        f"  friction     {result['friction_usage'] * 100:8.1f} %   of f_m mu g "
        f"(margin {result['friction_margin_mps2']:.2f} m/s^2)",
        f"  lateral      margin left {result['lat_margin_left_m']:.3f} m, "
        f"right {result['lat_margin_right_m']:.3f} m",
    ]
    return CommandResult(text="\n".join(lines), data=data)


def _ok(flag: bool) -> str:
    return "ok" if flag else "VIOLATED"


def _num(value: float | None) -> str:
    return "inf" if value is None or math.isinf(value) else f"{value:.2f}"
