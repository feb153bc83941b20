"""``vlm-case dataset render|check``: the scene-context dataset of rendered frames."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.cli.render_cmd import image_size
from vlm_case.config import VlmCaseConfig
from vlm_case.validation import InvalidInputError


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``dataset`` command group."""
    dataset = subparsers.add_parser("dataset", help="render or check the scene-context dataset")
    actions = dataset.add_subparsers(dest="dataset_command", required=True, metavar="ACTION")
    render = actions.add_parser(
        "render", help="render frames over the label grid with JSONL labels (resumable)"
    )
    render.add_argument("--n", type=int, default=10_560, help="number of frames")
    render.add_argument("--size", type=image_size, default=(1280, 720), metavar="WxH")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    render.add_argument("--out", type=Path, required=True, metavar="DIR")
    render.add_argument("--quiet", action="store_true", help="no progress line")
    add_json_flag(render)
    render.set_defaults(handler=render_command)
    check = actions.add_parser("check", help="load a dataset folder and count its labels")
    check.add_argument("directory", type=Path, metavar="DIR")
    add_json_flag(check)
    check.set_defaults(handler=check_command)


def render_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Render (or resume) the dataset."""
    from vlm_case.dataset.render import render_dataset

    del config
    if args.n < 1:
        raise InvalidInputError(f"--n: must be >= 1, got {args.n}")
    summary = render_dataset(
        args.out,
        args.n,
        args.size,
        args.seed,
        args.workers,
        progress=None if args.quiet else sys.stderr,
    )
    counts = ", ".join(f"{name} {count}" for name, count in summary.split_counts.items())
    return CommandResult(
        text=f"{args.out}: {summary.frames} frames ({summary.rendered} rendered now, "
        f"{summary.skipped} already there) in {summary.seconds:.1f} s; {counts}",
        data={
            "directory": str(args.out),
            "frames": summary.frames,
            "rendered": summary.rendered,
            "skipped": summary.skipped,
            "seconds": summary.seconds,
            "splits": summary.split_counts,
        },
    )


def check_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Load every split, check that each image exists, and count the labels."""
    from vlm_case.dataset.grid import Split
    from vlm_case.dataset.records import load_split

    del config
    splits: dict[str, int] = {}
    strata: Counter[str] = Counter()
    missing: list[str] = []
    for split in Split:
        path = args.directory / f"{split.value}.jsonl"
        if not path.exists():
            continue
        frames = load_split(args.directory, split)
        splits[split.value] = len(frames)
        for frame in frames:
            strata["/".join(frame.context.to_json_dict().values())] += 1
            if not frame.image_path.exists():
                missing.append(str(frame.image_path))
    if not splits:
        raise InvalidInputError(f"{args.directory}: no train.jsonl, val.jsonl or test.jsonl")
    if missing:
        raise InvalidInputError(
            f"{args.directory}: {len(missing)} images are missing, e.g. {missing[0]}"
        )
    sizes = sorted(strata.values())
    return CommandResult(
        text=f"{args.directory}: {sum(splits.values())} frames, "
        + ", ".join(f"{name} {count}" for name, count in splits.items())
        + f"; {len(strata)} label combinations, {sizes[0]}-{sizes[-1]} frames each",
        data={"directory": str(args.directory), "splits": splits, "strata": dict(strata)},
    )
