"""``vlm-case dataset render|check``: the scene-context dataset of rendered frames."""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from vlm_case.cli.output import CommandResult, add_json_flag
from vlm_case.cli.render_cmd import image_size
from vlm_case.config import VlmCaseConfig
from vlm_case.validation import InvalidInputError, check_seeds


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
    render.add_argument(
        "--route-span",
        type=route_span,
        default=(0.0, 1.0),
        metavar="START:END",
        help="take frames from this share of each route only, e.g. 0.7:1 (default 0:1)",
    )
    render.add_argument("--out", type=Path, required=True, metavar="DIR")
    render.add_argument("--quiet", action="store_true", help="no progress line")
    add_json_flag(render)
    render.set_defaults(handler=render_command)
    check = actions.add_parser("check", help="load a dataset folder and count its labels")
    check.add_argument("directory", type=Path, metavar="DIR")
    add_json_flag(check)
    check.set_defaults(handler=check_command)


def route_span(text: str) -> tuple[float, float]:
    """argparse type: ``START:END`` shares of a route."""
    try:
        start, end = (float(part) for part in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START:END, e.g. 0.7:1") from None
    return start, end


def render_command(args: argparse.Namespace, config: VlmCaseConfig) -> CommandResult:
    """Render (or resume) the dataset."""
    check_seeds("--seed", (args.seed,))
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
        route_span=args.route_span,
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
    """Load every split and check it: records, split disjointness, every image decoding whole.

    The images must decode completely, and to the manifest's size where the folder has a
    ``dataset.json``; no image may be listed twice, in one split or across two.
    """
    from vlm_case.dataset.grid import Split
    from vlm_case.dataset.images import image_problems
    from vlm_case.dataset.records import load_split
    from vlm_case.dataset.render import read_manifest

    del config
    directory: Path = args.directory
    if not directory.is_dir():
        raise InvalidInputError(f"{directory}: not a folder")
    manifest = read_manifest(directory)
    size = None if manifest is None else (manifest["size"][0], manifest["size"][1])
    splits: dict[str, int] = {}
    strata: Counter[str] = Counter()
    listed: dict[Path, str] = {}
    for split in Split:
        path = directory / f"{split.value}.jsonl"
        if not path.exists():
            continue
        frames = load_split(directory, split)
        if not frames:
            raise InvalidInputError(f"{path}: holds no records")
        splits[split.value] = len(frames)
        for frame in frames:
            strata["/".join(frame.context.to_json_dict().values())] += 1
            image = frame.image_path.resolve()
            if image in listed:
                raise InvalidInputError(
                    f"{frame.image_path}: listed in {listed[image]} and again in {split.value}"
                )
            listed[image] = split.value
    if not splits:
        raise InvalidInputError(f"{directory}: no train.jsonl, val.jsonl or test.jsonl")
    if manifest is not None and sum(splits.values()) != manifest["frames"]:
        raise InvalidInputError(
            f"{directory}: {sum(splits.values())} records, but dataset.json plans "
            f"{manifest['frames']} frames"
        )
    problems = image_problems(listed, size)
    if problems:
        first, why = next(iter(sorted(problems.items())))
        raise InvalidInputError(
            f"{directory}: {len(problems)} images are missing or unusable, e.g. {first} ({why})"
        )
    sizes = sorted(strata.values())
    return CommandResult(
        text=f"{directory}: {sum(splits.values())} frames, "
        + ", ".join(f"{name} {count}" for name, count in splits.items())
        + f"; {len(strata)} label combinations, {sizes[0]}-{sizes[-1]} frames each; every "
        "image decodes" + ("" if size is None else f" to {size[0]}x{size[1]}"),
        data={"directory": str(directory), "splits": splits, "strata": dict(strata)},
    )
