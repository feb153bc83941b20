"""``vlm-case context map | parse | eval | prompt``."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.cli.table1 import add_eval_arguments, evaluation_result
from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends.registry import BACKENDS
from vlm_case.context.labels import FIELD_TYPES, SceneContext
from vlm_case.context.mapping import to_parameters
from vlm_case.context.parser import MAX_ANSWER_CHARS, parse_context
from vlm_case.context.prompt import CONTEXT_PROMPT


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``context`` command group."""
    context = subparsers.add_parser("context", help="scene context: map, parse, prompt")
    actions = context.add_subparsers(dest="context_command", required=True, metavar="ACTION")

    mapping = actions.add_parser("map", help="labels -> theta = {mu, o_f}")
    for name, kind in FIELD_TYPES.items():
        mapping.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            required=True,
            choices=[member.value for member in kind],
        )
    add_json_flag(mapping)
    mapping.set_defaults(handler=run_map)

    parse = actions.add_parser(
        "parse", help="validate a model answer read on stdin (exit code 2 if invalid)"
    )
    add_json_flag(parse)
    parse.set_defaults(handler=run_parse)

    evaluate = actions.add_parser(
        "eval",
        help="the paper's Table 1 row for any context backend on a dataset folder",
    )
    evaluate.add_argument(
        "--context",
        choices=sorted(BACKENDS),
        default=None,
        help="the backend (default: the configuration's context.backend)",
    )
    add_eval_arguments(evaluate)
    add_json_flag(evaluate)
    evaluate.set_defaults(handler=run_eval)

    prompt = actions.add_parser("prompt", help="print the instruction prompt P")
    add_json_flag(prompt)
    prompt.set_defaults(handler=run_prompt)


def run_map(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Map four labels to the envelope parameters."""
    context = SceneContext.from_labels(
        args.road_surface, args.weather, args.time_of_day, args.illumination_assistance
    )
    theta = to_parameters(context, config.mapping)
    return CommandResult(
        text=f"mu = {theta.friction_coeff:g}, o_f = {theta.observability:.4f}",
        data={"mu": theta.friction_coeff, "o_f": theta.observability},
    )


def run_parse(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Parse the model answer on stdin; a ContextParseError becomes exit code 2."""
    del args, config
    answer = sys.stdin.read(MAX_ANSWER_CHARS + 1)
    context = parse_context(answer)
    labels = context.to_json_dict()
    return CommandResult(
        text=", ".join(f"{key} = {value}" for key, value in labels.items()),
        data=dict(labels),
    )


def run_eval(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Score the configured (or named) backend through the one evaluation path."""
    from vlm_case.context.backends.registry import make_backend
    from vlm_case.perception.evaluate import evaluate_folder

    settings = (
        config.context if args.context is None else replace(config.context, backend=args.context)
    )
    backend = make_backend(settings, seed=0)
    evaluation = evaluate_folder(backend, args.data, args.split)
    return evaluation_result(evaluation, args, f"context backend {settings.backend}")


def run_prompt(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Print the context-classification prompt."""
    del args, config
    return CommandResult(text=CONTEXT_PROMPT, data={"prompt": CONTEXT_PROMPT})
