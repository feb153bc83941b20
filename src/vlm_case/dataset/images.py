"""Checking a dataset's image files: each must decode, whole, to the size it should have."""

from __future__ import annotations

import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def image_problem(path: Path, size: tuple[int, int] | None = None) -> str:
    """Why an image file is not usable ("" if it decodes completely to ``size``).

    Args:
        path: the image.
        size: the expected (width, height); None accepts any size.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        if path.stat().st_size == 0:
            return "empty file"
        with Image.open(path) as image:
            if size is not None and image.size != size:
                width, height = image.size
                return f"{width}x{height}, not {size[0]}x{size[1]}"
            image.load()  # decodes every pixel: a truncated file fails here
    except FileNotFoundError:
        return "missing"
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as error:
        return f"does not decode ({error})"
    return ""


def image_problems(
    paths: Iterable[Path], size: tuple[int, int] | None = None, threads: int | None = None
) -> dict[Path, str]:
    """:func:`image_problem` for many files at once (decoding runs outside the GIL)."""
    listed = list(paths)
    workers = threads if threads is not None else min(8, os.cpu_count() or 1)
    with ThreadPoolExecutor(max_workers=max(workers, 1)) as pool:
        found = pool.map(lambda path: image_problem(path, size), listed)
        return {path: problem for path, problem in zip(listed, found, strict=True) if problem}
