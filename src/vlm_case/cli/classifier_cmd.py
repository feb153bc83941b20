"""``vlm-case classifier train|eval``: the embedded context classifier."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.cli.table1 import add_eval_arguments, evaluation_result
from vlm_case.config import VlmCaseConfig
from vlm_case.validation import InvalidInputError, check_seeds


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``classifier`` command group."""
    classifier = subparsers.add_parser(
        "classifier", help="train or evaluate the embedded classifier"
    )
    actions = classifier.add_subparsers(dest="classifier_command", required=True, metavar="ACTION")
    train = actions.add_parser(
        "train", help="train on a dataset folder's train split (needs the train extra: PyTorch)"
    )
    train.add_argument("--data", type=Path, required=True, metavar="DIR")
    train.add_argument("--out", type=Path, required=True, metavar="FILE", help="weights (.npz)")
    train.add_argument("--epochs", type=int, default=30)
    train.add_argument("--batch-size", type=int, default=64)
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--quiet", action="store_true", help="no progress lines")
    add_json_flag(train)
    train.set_defaults(handler=train_command)
    evaluate = actions.add_parser(
        "eval", help="the paper's Table 1 columns on a dataset folder (no PyTorch needed)"
    )
    add_eval_arguments(evaluate)
    evaluate.add_argument(
        "--weights",
        type=Path,
        default=None,
        metavar="FILE",
        help="default: the configuration's context.classifier_weights, else the shipped model",
    )
    add_json_flag(evaluate)
    evaluate.set_defaults(handler=eval_command)


def train_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Train and write the weights."""
    check_seeds("--seed", (args.seed,))
    from vlm_case.perception.config import ClassifierTrainingConfig
    from vlm_case.perception.train import train_classifier

    del config
    if args.epochs < 1 or args.batch_size < 1:
        raise InvalidInputError("--epochs and --batch-size must be >= 1")
    settings = ClassifierTrainingConfig(
        epochs=args.epochs, batch_size=args.batch_size, seed=args.seed
    )
    report = train_classifier(
        args.data, args.out, settings, progress=None if args.quiet else sys.stderr
    )
    fields = ", ".join(f"{k} {100 * v:.2f} %" for k, v in report.val_field_accuracy.items())
    return CommandResult(
        text=f"wrote {report.weights}: best epoch {report.best_epoch} of {report.epochs}, "
        f"val all-fields {100 * report.val_all_fields_accuracy:.2f} % ({fields}); "
        f"{report.train_frames} training frames, {report.seconds:.0f} s",
        data={
            "weights": str(report.weights),
            "best_epoch": report.best_epoch,
            "epochs": report.epochs,
            "val_all_fields_accuracy": report.val_all_fields_accuracy,
            "val_field_accuracy": report.val_field_accuracy,
            "train_frames": report.train_frames,
            "val_frames": report.val_frames,
            "seconds": report.seconds,
        },
    )


def eval_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Score the classifier on a split and write its predictions."""
    from vlm_case.context.backends.classifier import ClassifierBackend
    from vlm_case.perception.evaluate import evaluate_folder

    weights = args.weights or config.context.classifier_weights
    reader = ClassifierBackend.load(weights)
    evaluation = evaluate_folder(reader, args.data, args.split)
    return evaluation_result(evaluation, args, f"classifier ({weights or 'shipped'})")
