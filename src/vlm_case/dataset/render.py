"""Rendering a planned dataset: several workers, resumable, with a progress line.

1. The folder's ``dataset.json`` records (frames, seed, size). A folder that already holds
   a dataset with other settings is refused, and so is a non-empty folder without a
   ``dataset.json`` (another tool's data is never adopted or overwritten); a folder with the
   same settings is resumed.
2. Temporary images left by a killed render are deleted. Every planned frame whose image is
   missing or does not decode, whole, to the planned size is rendered by a worker process
   (each with its own OpenGL context; Mesa single-threaded, so the workers use the cores).
   An image is written under a temporary name and renamed, so an interrupted run never
   leaves a partial image under the real name. Workers exit when the main process dies.
3. The label files (``train.jsonl``, ``val.jsonl``, ``test.jsonl``) and ``meta.jsonl``
   (town, pose, lead gap, seeds and CARLA-style conditions of every frame) are written from
   the plan, so they are the same whether the run was interrupted or not.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from vlm_case.dataset.grid import SPLIT_SHARES
from vlm_case.dataset.images import image_problems
from vlm_case.dataset.plan import FramePlan, plan_dataset, town_route
from vlm_case.dataset.records import record_for, write_split
from vlm_case.sim.camera.renderer import Renderer
from vlm_case.user_files import read_text_file
from vlm_case.validation import InvalidInputError, json_safe, write_failure
from vlm_case.workers import exit_with_parent

MANIFEST = "dataset.json"
FORMAT = "vlm-case scene-context dataset"
PARTIAL_PREFIX = "."
"""Images being written carry this prefix (hidden) until they are renamed into place."""


@dataclass(frozen=True, slots=True)
class DatasetSummary:
    """What a render run did."""

    directory: Path
    frames: int
    rendered: int
    skipped: int
    seconds: float
    split_counts: dict[str, int]


_renderer: Any = None


def _start_worker(width: int, height: int, parent_pid: int) -> None:
    global _renderer
    exit_with_parent(parent_pid)
    _renderer = Renderer(width, height)


def _render_frame(frame: FramePlan, directory: str) -> int:
    from PIL import Image

    from vlm_case.sim.camera.appearance import appearance_for
    from vlm_case.sim.camera.scene import TOWN_LAYOUTS, lead_centre_s_m

    route = town_route(frame.town)
    appearance = appearance_for(frame.conditions, np.random.default_rng([frame.seed, 1]))
    lead = None
    if frame.lead_gap_m is not None:
        lead = lead_centre_s_m(frame.s_m, frame.lead_gap_m)
    image = _renderer.render(
        route,
        frame.s_m,
        appearance,
        lateral_offset_m=frame.lateral_offset_m,
        heading_error_rad=frame.heading_error_rad,
        lead_s_m=lead,
        layout=TOWN_LAYOUTS[frame.town],
        seed=frame.seed,
    ).image
    target = Path(directory) / frame.image_name
    partial = target.with_name(f"{PARTIAL_PREFIX}{target.stem}.{os.getpid()}.png")
    try:
        Image.fromarray(image).save(partial, compress_level=1)
        partial.replace(target)
    finally:
        partial.unlink(missing_ok=True)
    return frame.index


class _Progress:
    """A one-line progress report on a terminal; a line per 5 % otherwise."""

    def __init__(self, total: int, stream: IO[str] | None) -> None:
        self.total, self.stream = total, stream
        self.done, self.start = 0, time.perf_counter()
        self._last_print, self._last_share = 0.0, -1
        self._tty = bool(stream is not None and stream.isatty())

    def step(self) -> None:
        self.done += 1
        if self.stream is None:
            return
        now = time.perf_counter()
        share = int(20 * self.done / max(self.total, 1))
        if self._tty and now - self._last_print < 0.5 and self.done < self.total:
            return
        if not self._tty and share == self._last_share and self.done < self.total:
            return
        self._last_print, self._last_share = now, share
        rate = self.done / max(now - self.start, 1e-9)
        left = (self.total - self.done) / max(rate, 1e-9)
        line = (
            f"dataset: {self.done}/{self.total} frames ({100 * self.done / self.total:.1f} %), "
            f"{rate:.1f} frames/s, {left / 60:.1f} min left"
        )
        self.stream.write(("\r" + line) if self._tty else line + "\n")
        if self._tty and self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def read_manifest(directory: Path) -> dict[str, Any] | None:
    """The folder's ``dataset.json``, or None if it has none.

    Raises:
        InvalidInputError: the manifest is unreadable or not a vlm-case dataset manifest.
    """
    path = directory / MANIFEST
    if not path.exists():
        return None
    text = read_text_file(path, "dataset manifest", InvalidInputError, max_bytes=1 << 20)
    try:
        manifest = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as error:
        raise InvalidInputError(f"{path}: unreadable manifest ({error})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise InvalidInputError(f"{path}: not a {FORMAT} manifest")
    size = manifest.get("size")
    if not (
        isinstance(size, list)
        and len(size) == 2
        and all(isinstance(v, int) and v > 0 for v in size)
        and isinstance(manifest.get("frames"), int)
    ):
        raise InvalidInputError(f"{path}: malformed manifest (frames and size [W, H] needed)")
    return manifest


def _check_folder(directory: Path, manifest: dict[str, Any]) -> None:
    """Refuse a folder that holds another dataset, or anything that is not a dataset."""
    if directory.exists() and not directory.is_dir():
        raise InvalidInputError(f"{directory}: exists and is not a folder")
    existing = read_manifest(directory) if directory.exists() else None
    if existing is None:
        if directory.exists() and any(directory.iterdir()):
            raise InvalidInputError(
                f"{directory}: not empty and has no {MANIFEST}, so it is not a vlm-case "
                "dataset; choose an empty or new --out"
            )
        return
    for key in ("format", "frames", "seed", "size", "route_span"):
        if existing.get(key, [0.0, 1.0] if key == "route_span" else None) != manifest[key]:
            raise InvalidInputError(
                f"{directory} holds a dataset with {key} = {existing.get(key)!r}, not "
                f"{manifest[key]!r}: choose another --out or the same settings to resume"
            )


def _frames_to_render(
    directory: Path, frames: list[FramePlan], size: tuple[int, int]
) -> list[FramePlan]:
    """Frames whose image is missing or unusable (stale temporaries are deleted first)."""
    for partial in (directory / "images").glob(f"{PARTIAL_PREFIX}*.png"):
        partial.unlink(missing_ok=True)
    present = [frame for frame in frames if (directory / frame.image_name).exists()]
    broken = image_problems((directory / frame.image_name for frame in present), size)
    return [
        frame
        for frame in frames
        if not (directory / frame.image_name).exists() or directory / frame.image_name in broken
    ]


def render_dataset(
    directory: Path | str,
    n_frames: int,
    size: tuple[int, int] = (1280, 720),
    seed: int = 0,
    workers: int | None = None,
    progress: IO[str] | None = sys.stderr,
    route_span: tuple[float, float] = (0.0, 1.0),
) -> DatasetSummary:
    """Render (or finish rendering) a dataset into ``directory`` (see module docstring).

    Args:
        route_span: the share of each route the frames come from (see
            :func:`~vlm_case.dataset.plan.plan_dataset`).
    """
    width, height = size
    workers = workers if workers is not None else max(os.cpu_count() or 1, 1)
    if workers < 1:
        raise InvalidInputError(f"workers: must be >= 1, got {workers}")
    directory = Path(directory)
    frames = plan_dataset(n_frames, seed, route_span)
    manifest = {
        "format": FORMAT,
        "version": 1,
        "frames": n_frames,
        "seed": seed,
        "size": [width, height],
        "route_span": list(route_span),
    }
    _check_folder(directory, manifest)
    # A worker that cannot make an OpenGL context only breaks the pool; ask here first, so a
    # machine without EGL gets the renderer's own message and no files are written.
    Renderer(16, 16).close()
    (directory / "images").mkdir(parents=True, exist_ok=True)
    (directory / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    missing = _frames_to_render(directory, frames, size)
    start = time.perf_counter()
    bar = _Progress(len(missing), progress)
    if missing:
        context = multiprocessing.get_context("spawn")  # no OpenGL state crosses a fork
        with ProcessPoolExecutor(
            max_workers=min(workers, len(missing)),
            mp_context=context,
            initializer=_start_worker,
            initargs=(width, height, os.getpid()),
        ) as pool:
            try:
                for _ in pool.map(
                    _render_frame, missing, [str(directory)] * len(missing), chunksize=8
                ):
                    bar.step()
            except OSError as error:
                raise write_failure(
                    str(directory),
                    error,
                    "the frames written before are whole; rerun to resume",
                ) from None
    by_split: dict[str, list[dict[str, str]]] = {split.value: [] for split in SPLIT_SHARES}
    for frame in frames:
        by_split[frame.split.value].append(record_for(frame.image_name, frame.context))
    for name, records in by_split.items():
        write_split(directory / f"{name}.jsonl", records)
    write_split(directory / "meta.jsonl", (_meta(frame) for frame in frames))
    return DatasetSummary(
        directory=directory,
        frames=n_frames,
        rendered=len(missing),
        skipped=n_frames - len(missing),
        seconds=time.perf_counter() - start,
        split_counts={name: len(records) for name, records in by_split.items()},
    )


def _meta(frame: FramePlan) -> dict[str, Any]:
    record: dict[str, Any] = json_safe(
        {
            "image": frame.image_name,
            "split": frame.split.value,
            "town": frame.town,
            "s_m": frame.s_m,
            "lateral_offset_m": frame.lateral_offset_m,
            "heading_error_rad": frame.heading_error_rad,
            "lead_gap_m": frame.lead_gap_m,
            "seed": frame.seed,
            "conditions": asdict(frame.conditions),  # StrEnums serialise as text
        }
    )
    return record
