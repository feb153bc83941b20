"""``vlm-case vlm finetune | eval | merge``: the Qwen3-VL context reader (the ``vlm`` extra)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from vlm_case.cli.options import add_settings_options, settings_from_args
from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.cli.table1 import add_eval_arguments, evaluation_result
from vlm_case.config import VlmCaseConfig
from vlm_case.context.backends.config import Decoding
from vlm_case.perception.config import FinetuneConfig
from vlm_case.validation import InvalidInputError


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``vlm`` command group."""
    vlm = subparsers.add_parser("vlm", help="fine-tune, evaluate or merge the Qwen3-VL reader")
    actions = vlm.add_subparsers(dest="vlm_command", required=True, metavar="ACTION")

    finetune = actions.add_parser(
        "finetune", help="LoRA fine-tuning on a dataset folder (the paper's recipe by default)"
    )
    finetune.add_argument("--model", required=True, metavar="PATH_OR_ID")
    finetune.add_argument("--data", type=Path, required=True, metavar="DIR")
    finetune.add_argument("--out", type=Path, required=True, metavar="DIR")
    add_settings_options(
        finetune,
        FinetuneConfig,
        flags={"quantize_4bit": "--qlora"},
        helps={
            "last_layers": "adapt q/v of this many last decoder layers",
            "eval_every": "validate and checkpoint every this many steps",
            "val_frames": "validate on the first this many val frames (None: all)",
            "quantize_4bit": "4-bit NF4 base weights (GPU)",
            "dtype": "auto, bfloat16, float16 or float32",
            "device": "auto, cpu, cuda or cuda:N",
        },
    )
    finetune.add_argument(
        "--overwrite", action="store_true", help="start afresh instead of resuming --out"
    )
    finetune.add_argument("--quiet", action="store_true", help="no progress lines")
    add_json_flag(finetune)
    finetune.set_defaults(handler=finetune_command)

    evaluate = actions.add_parser(
        "eval", help="the paper's Table 1 row for a checkpoint (and adapter) on a dataset folder"
    )
    evaluate.add_argument(
        "--model", default=None, metavar="PATH_OR_ID", help="default: context.transformers.model"
    )
    evaluate.add_argument("--adapter", type=Path, default=None, metavar="DIR")
    add_eval_arguments(evaluate)
    evaluate.add_argument("--decoding", choices=[d.value for d in Decoding], default=None)
    evaluate.add_argument("--max-pixels", type=int, default=None)
    evaluate.add_argument("--device", default=None, help="auto, cpu, cuda or cuda:N")
    add_json_flag(evaluate)
    evaluate.set_defaults(handler=eval_command)

    merge = actions.add_parser(
        "merge", help="fold an adapter into the base weights (a plain checkpoint folder)"
    )
    merge.add_argument("--model", required=True, metavar="PATH_OR_ID")
    merge.add_argument("--adapter", type=Path, required=True, metavar="DIR")
    merge.add_argument("--out", type=Path, required=True, metavar="DIR")
    merge.add_argument("--device", default="cpu")
    add_json_flag(merge)
    merge.set_defaults(handler=merge_command)


def finetune_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Train (or resume) an adapter and report the kept checkpoint."""
    from vlm_case.perception.finetune import finetune

    del config
    settings = settings_from_args(FinetuneConfig, args)
    report = finetune(
        args.model,
        args.data,
        args.out,
        settings,
        overwrite=args.overwrite,
        progress=None if args.quiet else sys.stderr,
    )
    resumed = f", resumed from step {report.resumed_from}" if report.resumed_from else ""
    return CommandResult(
        text=f"adapter: {report.adapter} (step {report.best_step} of {report.steps}, val "
        f"all-fields {100 * report.best_val_accuracy:.2f} %); {report.seconds:.0f} s{resumed}",
        data={
            "adapter": str(report.adapter),
            "steps": report.steps,
            "resumed_from": report.resumed_from,
            "best_step": report.best_step,
            "best_val_all_fields_accuracy": report.best_val_accuracy,
            "final_loss": report.final_loss,
            "seconds": report.seconds,
        },
    )


def eval_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Score a checkpoint (and adapter) through the one evaluation path."""
    from vlm_case.context.backends.transformers_vlm import TransformersBackend
    from vlm_case.perception.evaluate import evaluate_folder

    settings = config.context.transformers
    changes: dict[str, object] = {}
    if args.model is not None:
        changes["model"] = args.model
    if args.adapter is not None:
        changes["adapter"] = str(args.adapter)
    if args.decoding is not None:
        changes["decoding"] = Decoding(args.decoding)
    if args.max_pixels is not None:
        changes["max_pixels"] = args.max_pixels
    if args.device is not None:
        changes["device"] = args.device
    settings = replace(settings, **changes)  # type: ignore[arg-type]
    if not Path(args.data).is_dir():
        raise InvalidInputError(f"--data {args.data}: no such folder")
    reader = TransformersBackend(settings)
    evaluation = evaluate_folder(reader, args.data, args.split)
    described = f"{settings.model}" + (
        f" + {settings.adapter}" if settings.adapter else " (zero-shot)"
    )
    return evaluation_result(evaluation, args, described)


def merge_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Write the merged checkpoint."""
    from vlm_case.perception.finetune import merge_adapter

    del config
    out = merge_adapter(args.model, args.adapter, args.out, device=args.device)
    return CommandResult(text=f"wrote {out}", data={"out": str(out)})
