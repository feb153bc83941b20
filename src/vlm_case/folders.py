"""Folders the tool owns: the only folders it may replace or clear, and only what it wrote.

A command that writes a folder (a run, a fine-tuning run) may be told to ``--overwrite`` one
that exists. It then replaces it only if the folder is one this tool wrote: its marker file
is there and says so (:attr:`Ownership.is_marker`), and every entry in it is one the tool
writes there (:attr:`Ownership.entries`). A folder with anything else in it (a thesis, a
subfolder, a link) is refused, naming what is foreign, and nothing in it is touched. Removal
goes by name, so a file that appears while a command runs is never deleted with the rest.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

MARKER_MAX_BYTES = 1 << 20
"""A marker file is read only up to this size; a larger one is not a marker."""


@dataclass(frozen=True)
class Ownership:
    """What makes a folder one the tool wrote, and what it writes there.

    Attributes:
        what: the kind of folder, for messages ("a vlm-case run folder").
        marker: the file that says the tool wrote the folder.
        is_marker: whether a folder's marker (its bytes, at most :data:`MARKER_MAX_BYTES`)
            and the folder itself say the tool wrote it.
        files: the regular files the tool writes there (the marker included).
        folders: the subfolders the tool writes there (removed whole: the tool writes all
            that is in them).
    """

    what: str
    marker: str
    is_marker: Callable[[bytes, Path], bool]
    files: frozenset[str]
    folders: frozenset[str] = frozenset()

    def owns(self, entry: Path) -> bool:
        """Whether ``entry`` (in a folder) is one the tool writes: a listed regular file or
        folder, never a link."""
        if entry.is_symlink():
            return False
        if entry.name in self.files:
            return entry.is_file()
        return entry.name in self.folders and entry.is_dir()


def _read_marker(path: Path) -> bytes | None:
    """The marker's bytes, or None if it is not a regular file of bounded size."""
    if path.is_symlink() or not path.is_file():
        return None
    try:
        with path.open("rb") as stream:
            data = stream.read(MARKER_MAX_BYTES + 1)
    except OSError:
        return None
    return data if len(data) <= MARKER_MAX_BYTES else None


def refusal(directory: Path, ownership: Ownership) -> str:
    """Why ``directory`` may not be replaced or cleared ("" if it may: empty, or written by
    the tool and holding nothing else)."""
    try:
        entries = sorted(directory.iterdir())
    except OSError as error:
        return f"{directory}: cannot be read ({error.strerror})"
    if not entries:
        return ""
    foreign = [entry.name for entry in entries if not ownership.owns(entry)]
    if foreign:
        shown = ", ".join(foreign[:3]) + (
            f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
        )
        return f"{directory}: holds what this tool did not write ({shown}); refusing to replace it"
    marker = _read_marker(directory / ownership.marker)
    if marker is None or not ownership.is_marker(marker, directory):
        return (
            f"{directory}: is not {ownership.what} (no valid {ownership.marker}); "
            "refusing to replace it"
        )
    return ""


def remove_owned(directory: Path, ownership: Ownership) -> bool:
    """Delete what the tool wrote in ``directory``, by name, then the folder if that leaves it
    empty; True if the folder is gone. Anything else (a file added meanwhile) stays, with the
    folder."""
    for name in ownership.files:
        path = directory / name
        if ownership.owns(path):
            path.unlink(missing_ok=True)
    for name in ownership.folders:
        path = directory / name
        if ownership.owns(path):
            shutil.rmtree(path, ignore_errors=True)
    try:
        os.rmdir(directory)
    except FileNotFoundError:
        return True
    except OSError:
        return False
    return True
