"""``vlm-case demo``: the envelope across the paper's conditions, in one table."""

from __future__ import annotations

import argparse
import math

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.config import VlmCaseConfig
from vlm_case.context.mapping import to_parameters
from vlm_case.envelope.envelope import Action, LaneState, evaluate_envelope
from vlm_case.envelope.friction_circle import friction_limit_mps2
from vlm_case.scenarios.paper import CONDITIONS

SPEED_MPS = 25.0
"""90 km/h, the top speed of the paper's Town04 runs."""

TIGHTEST_RADIUS_M = 195.5
"""Tightest arc of the Town04 route."""


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` command."""
    parser = subparsers.add_parser(
        "demo", help="show how the envelope tightens across the paper's conditions"
    )
    add_json_flag(parser)
    parser.set_defaults(handler=run_demo)


def run_demo(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """For each condition: theta, the safe gap at 90 km/h, and the curve-speed limit."""
    del args
    rows = []
    for condition in CONDITIONS.values():
        theta = to_parameters(condition.context, config.mapping)
        following = evaluate_envelope(
            LaneState(0.0, 0.0, SPEED_MPS, gap_m=math.inf, lead_speed_mps=SPEED_MPS),
            Action(0.0, 0.0),
            theta,
            config.envelope,
        )
        limit = float(friction_limit_mps2(theta.friction_coeff, config.envelope))
        rows.append(
            {
                "condition": condition.condition_id,
                "description": condition.description,
                "mu": theta.friction_coeff,
                "o_f": theta.observability,
                "braking_mps2": float(following.braking_mps2),
                "d_lon_m": float(following.d_lon_m),
                "observability_margin_m": float(following.observability_margin_m),
                "curve_speed_limit_kph": 3.6 * math.sqrt(limit * TIGHTEST_RADIUS_M),
            }
        )
    header = (
        "Safe following gap d_lon behind a lead, both at 90 km/h on a straight road, and the\n"
        f"friction-limited speed on Town04's tightest arc (R = {TIGHTEST_RADIUS_M} m), "
        "per condition:\n\n"
        f"{'cond':<5}{'context':<40}{'mu':>5}{'o_f':>7}{'b m/s2':>8}"
        f"{'d_lon m':>9}{'vis. m':>8}{'v_curve':>9}"
    )
    lines = [header]
    for row in rows:
        lines.append(
            f"{row['condition']:<5}{row['description']:<40}{row['mu']:>5.2f}{row['o_f']:>7.3f}"
            f"{row['braking_mps2']:>8.2f}{row['d_lon_m']:>9.1f}"
            f"{row['observability_margin_m']:>8.1f}{row['curve_speed_limit_kph']:>6.1f} km/h"
        )
    lines.append(
        "\nLower friction lowers the braking the RSS gap may assume and the curve speed;"
        "\nlower observability adds the visibility margin. Try `vlm-case envelope --help`."
    )
    return CommandResult(text="\n".join(lines), data={"speed_mps": SPEED_MPS, "conditions": rows})
