"""How every command reports: human text, or one JSON object on the last line with --json."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from vlm_case.validation import json_safe


@dataclass(frozen=True, slots=True)
class CommandResult:
    """What a command produced: text for people and the same facts as a JSON object, and
    the exit code (non-zero when the command finished but part of its work failed)."""

    text: str
    data: dict[str, Any]
    exit_code: int = 0


def emit(result: CommandResult, as_json: bool) -> None:
    """Print a result; with ``as_json`` the last line is one JSON object."""
    if as_json:
        print(json.dumps(json_safe(result.data), allow_nan=False))
    else:
        print(result.text)


def finite_float(text: str) -> float:
    """argparse type: a finite number (rejects nan and inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def bounded_float(limit: float, what: str) -> Callable[[str], float]:
    """argparse type: a finite number of magnitude at most ``limit`` (beyond: not physical).

    Args:
        limit: the largest magnitude accepted.
        what: what the limit is, for the message (e.g. "any road vehicle's speed").
    """

    def parse(text: str) -> float:
        value = finite_float(text)
        if abs(value) > limit:
            raise argparse.ArgumentTypeError(f"{text!r} is beyond {what} (|value| <= {limit:g})")
        return value

    return parse


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """Give a (sub)command the --json switch."""
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object on the last line"
    )
