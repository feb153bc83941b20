"""Entry point of the ``vlm-case`` command line.

Every command prints human-readable text, or with ``--json`` one JSON object on its last
line. Bad input exits with code 2 and a one-line message on stderr naming what is wrong.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from vlm_case import __version__
from vlm_case.cli import (
    bench_cmd,
    classifier_cmd,
    context_cmd,
    dataset_cmd,
    demo,
    envelope_cmd,
    experiment_cmd,
    render_cmd,
    reproduce_cmd,
    route_cmd,
    run_cmd,
    study_cmd,
    vlm_cmd,
)
from vlm_case.cli.output import CommandResult, add_json_flag, emit
from vlm_case.config import VlmCaseConfig, dump_config, load_config
from vlm_case.context.parser import ContextParseError
from vlm_case.user_files import shown_path
from vlm_case.validation import (
    ConfigError,
    InvalidInputError,
    UnavailableError,
    WriteFaultError,
    to_plain,
)

EXIT_BAD_INPUT = 2
EXIT_FAULT = 1


def _config_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    del args
    return CommandResult(text=dump_config(config).rstrip(), data={"config": to_plain(config)})


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (exposed for tests and documentation)."""
    parser = argparse.ArgumentParser(
        prog="vlm-case",
        description="Context-adaptive safety envelopes for autonomous driving (VLM-CASE).",
    )
    parser.add_argument("--version", action="version", version=f"vlm-case {__version__}")
    parser.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="YAML file overriding the default parameters (unknown keys are errors)",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo.register(subparsers)
    context_cmd.register(subparsers)
    envelope_cmd.register(subparsers)
    run_cmd.register(subparsers)
    route_cmd.register(subparsers)
    render_cmd.register(subparsers)
    dataset_cmd.register(subparsers)
    classifier_cmd.register(subparsers)
    vlm_cmd.register(subparsers)
    bench_cmd.register(subparsers)
    experiment_cmd.register(subparsers)
    reproduce_cmd.register(subparsers)
    study_cmd.register(subparsers)
    config_parser = subparsers.add_parser("config", help="print the resolved configuration")
    add_json_flag(config_parser)
    config_parser.set_defaults(handler=_config_command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
        result = args.handler(args, config)
    except ContextParseError as error:
        print(f"vlm-case: invalid model answer ({error.kind}): {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ConfigError, InvalidInputError, ValueError, UnavailableError) as error:
        print(f"vlm-case: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except WriteFaultError as error:
        print(f"vlm-case: error: {error}", file=sys.stderr)
        return EXIT_FAULT
    except OSError as error:  # a fault of the machine no layer foresaw: one line still
        where = f"{shown_path(error.filename)}: " if error.filename else ""
        print(f"vlm-case: error: {where}{error.strerror or error}", file=sys.stderr)
        return EXIT_FAULT
    try:
        emit(result, as_json=bool(getattr(args, "json", False)))
        sys.stdout.flush()
    except BrokenPipeError:
        # The reader went away (``vlm-case ... | head``): not an error of ours. Point stdout
        # at /dev/null so the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return int(result.exit_code)


if __name__ == "__main__":
    sys.exit(main())
