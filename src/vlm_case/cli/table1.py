"""The paper's Table 1 row, as every ``eval`` command prints it, and the predictions file."""

from __future__ import annotations

import argparse
from pathlib import Path

from vlm_case.cli.output import CommandResult
from vlm_case.perception.evaluate import Evaluation, write_predictions

HEADER = "road surface  weather  time of day  illumination  all fields  inference (ms)"


def add_eval_arguments(parser: argparse.ArgumentParser) -> None:
    """--data, --split and --predictions, as every eval command takes them."""
    parser.add_argument("--data", type=Path, required=True, metavar="DIR")
    parser.add_argument("--split", choices=("train", "val", "test", "all"), default="test")
    parser.add_argument(
        "--predictions",
        type=Path,
        default=None,
        metavar="FILE",
        help="per-frame predictions as JSONL (default DIR/predictions-<split>.jsonl)",
    )


def evaluation_result(
    evaluation: Evaluation, args: argparse.Namespace, reader: str
) -> CommandResult:
    """Write the predictions and return the row (``reader`` names what was scored)."""
    out = args.predictions or args.data / f"predictions-{args.split}.jsonl"
    write_predictions(evaluation, out)
    fields = evaluation.field_accuracy
    row = (
        f"{100 * fields['road_surface']:12.2f}  {100 * fields['weather']:7.2f}  "
        f"{100 * fields['time_of_day']:11.2f}  {100 * fields['illumination_assistance']:12.2f}  "
        f"{100 * evaluation.all_fields_accuracy:10.2f}  {1e3 * evaluation.mean_inference_s:14.2f}"
    )
    return CommandResult(
        text=f"{reader} on {args.data} ({args.split}, {evaluation.frames} frames), accuracy "
        f"in %:\n{HEADER}\n{row}\npredictions: {out}",
        data={
            **evaluation.to_json(),
            "reader": reader,
            "split": args.split,
            "predictions": str(out),
        },
    )
