"""Where a command writes: output paths checked before any work, files written whole.

A command that writes a file or a folder names it with ``--out``. Before anything runs, the
path is checked (:func:`output_path`): it must name something of its own (not ``/``; a
folder replaced whole, not the working folder or one that holds it), its name must leave
room for the sibling a write stages through, every parent must be a folder, and the path
must not be a symbolic link (a link is never written through: its target could be anyone's
file). A file is then written beside its final name and renamed over it
(:func:`write_file`), so a reader never sees half of it, and a failed write leaves nothing
behind.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from pathlib import Path

from vlm_case.user_files import shown_path
from vlm_case.validation import InvalidInputError, write_failure

NAME_MAX_BYTES = 200
"""The longest file or folder name written (file systems allow 255 bytes; a staged write
adds a prefix and a suffix to the name)."""


def output_path(path: Path, what: str, *, replaced: bool = False) -> Path:
    """``path`` made absolute (links not followed), once it is fit to be written.

    Args:
        path: the path given.
        what: what is written there, for the messages.
        replaced: the entry is replaced whole (a run folder), so it may be neither the
            working folder nor one that holds it.

    Raises:
        InvalidInputError: naming the path: it names no entry of its own (``/``; with
            ``replaced``, ``.`` or a folder holding it), its name is too long, a parent is
            not a folder, it is a symbolic link, or it cannot be looked at.
    """
    shown = shown_path(path)
    try:
        absolute = Path(os.path.abspath(os.fspath(path)))
    except (ValueError, OSError) as error:
        raise InvalidInputError(f"{shown}: not a usable {what} path ({error})") from None
    if absolute.parent == absolute:
        raise InvalidInputError(f"{shown}: names no {what} of its own; give a new name")
    try:
        here = Path.cwd()
    except OSError:
        here = None
    if replaced and here is not None and (absolute == here or absolute in here.parents):
        raise InvalidInputError(
            f"{shown}: is the working folder or holds it; give the {what} a name of its own"
        )
    if len(os.fsencode(absolute.name)) > NAME_MAX_BYTES:
        raise InvalidInputError(
            f"{shown_path(absolute.name[:40])}...: a {what} name may have at most "
            f"{NAME_MAX_BYTES} bytes"
        )
    try:
        for parent in reversed(absolute.parents):
            if parent.exists() and not parent.is_dir():
                raise InvalidInputError(
                    f"{shown}: cannot create it (a parent is a file: {shown_path(parent)})"
                )
        if absolute.is_symlink():
            raise InvalidInputError(
                f"{shown}: is a symbolic link; vlm-case does not write through links"
            )
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InvalidInputError(f"{shown}: cannot write the {what} there ({reason})") from None
    return absolute


def new_file(path: Path, what: str, *, overwrite: bool = False) -> Path:
    """:func:`output_path` for one file that must not exist yet (or, with ``overwrite``,
    may be a regular file, which is then replaced).

    Raises:
        InvalidInputError: as :func:`output_path`, or the path exists (and ``overwrite`` is
            off, or it is not a regular file).
    """
    absolute = output_path(path, what)
    if absolute.exists():
        if not absolute.is_file():
            raise InvalidInputError(f"{shown_path(path)}: exists and is not a file")
        if not overwrite:
            raise InvalidInputError(
                f"{shown_path(path)}: already exists (pass --overwrite to replace it)"
            )
    return absolute


def output_folder(path: Path, what: str) -> Path:
    """:func:`output_path` for a folder that is created if missing (files in it are the
    command's own and are replaced).

    Raises:
        InvalidInputError: as :func:`output_path`, the path is a file, or it cannot be made.
    """
    absolute = output_path(path, what)
    if absolute.exists() and not absolute.is_dir():
        raise InvalidInputError(f"{shown_path(path)}: exists and is not a folder")
    try:
        absolute.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InvalidInputError(f"{shown_path(path)}: cannot create it ({reason})") from None
    return absolute


def write_file(path: Path, write: Callable[[Path], object], what: str = "file") -> Path:
    """Write a file whole: ``write`` fills a staged sibling (same suffix, so a writer that
    picks the format from it still can), which is then renamed over ``path`` (a link there
    is replaced, never followed). If ``write`` fails, the sibling is removed and ``path`` is
    left as it was.

    Raises:
        InvalidInputError: the folder cannot be made.
        WriteFaultError: the file cannot be written (a full disk, a read-only folder).
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InvalidInputError(
            f"{shown_path(path)}: cannot create its folder ({reason})"
        ) from None
    staged = path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")
    try:
        write(staged)
        os.replace(staged, path)
    except OSError as error:
        raise write_failure(shown_path(path), error, f"no {what} was written there") from None
    finally:
        with contextlib.suppress(OSError):
            staged.unlink()
    return path
