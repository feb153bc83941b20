"""Compiling CasADi functions to cached shared libraries with the system C compiler.

The plant's integrator and the MPC's NLP functions run several times faster compiled than in
CasADi's virtual machine. :func:`load_compiled` generates the C source, names the library
after the SHA-256 of that source and the compiler flags, compiles it only when no verified
library of that name is in the cache (``$VLM_CASE_CACHE_DIR`` or ``~/.cache/vlm-case``), and
loads it.

A cache must never take the process down with it. Loading a truncated or overwritten shared
library can kill a process with SIGBUS before any Python code sees an error, so:

1. Every library is written with a record beside it (``NAME.so.sha256``: its size and
   SHA-256), both under temporary names renamed into place, so concurrent processes never
   see half a file.
2. Before loading, the library is checked against its record. A library that fails the check
   (or has no record) is rebuilt, and stderr says so once.
3. A library that passes the check but fails to load is rebuilt once more; if that fails too,
   the caller gets a :class:`CompileError` (and runs interpreted where it may).
"""

from __future__ import annotations

import enum
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

CACHE_ENV = "VLM_CASE_CACHE_DIR"
"""Environment variable naming the cache directory for compiled libraries."""

T = TypeVar("T")

_REPORTED: set[Path] = set()
"""Libraries whose repair was already announced by this process."""


class CompileMode(enum.StrEnum):
    """Whether CasADi functions are compiled to C."""

    AUTO = "auto"  # compile when a C compiler is found, else interpret (with a warning)
    COMPILED = "compiled"  # compile or raise
    INTERPRETED = "interpreted"  # CasADi's virtual machine only


class CompileError(OSError):
    """No C compiler, or the compiler failed, or the compiled library cannot be loaded."""


def compiled_where_possible(
    compile_it: Callable[[], T],
    interpreted: T,
    mode: CompileMode,
    what: str,
    errors: tuple[type[Exception], ...] = (CompileError,),
) -> tuple[T, bool]:
    """``compile_it()`` unless ``mode`` is interpreted, and whether it was compiled.

    A failure (one of ``errors``) raises in the compiled mode; in the automatic mode
    ``interpreted`` is returned instead, with a warning that ``what`` runs interpreted.
    """
    if mode is CompileMode.INTERPRETED:
        return interpreted, False
    try:
        return compile_it(), True
    except errors as error:
        if mode is CompileMode.COMPILED:
            raise
        warnings.warn(f"{what} runs interpreted (slower): {error}", stacklevel=3)
        return interpreted, False


def cache_dir(kind: str) -> Path:
    """The cache folder for one kind of library (``plants``, ``mpc``)."""
    configured = os.environ.get(CACHE_ENV)
    base = Path(configured) if configured else Path.home() / ".cache" / "vlm-case"
    return base / kind


def find_compiler() -> str:
    """The C compiler to use (``$CC``, else ``cc``, else ``gcc``)."""
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if compiler is None:
        raise CompileError("no C compiler found (set CC or install gcc)")
    return compiler


def record_path(library: Path) -> Path:
    """The size-and-digest record kept beside a cached library."""
    return library.with_name(library.name + ".sha256")


def _fingerprint(path: Path) -> dict[str, object]:
    data = path.read_bytes()
    return {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}


def library_problem(library: Path) -> str:
    """Why a cached library must not be loaded ("" if it matches its record)."""
    if not library.is_file():
        return "missing"
    try:
        recorded = json.loads(record_path(library).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "it has no valid size-and-digest record"
    if not isinstance(recorded, dict):
        return "it has no valid size-and-digest record"
    if library.stat().st_size != recorded.get("size"):
        return f"its size {library.stat().st_size} differs from the recorded {recorded.get('size')}"
    if _fingerprint(library)["sha256"] != recorded.get("sha256"):
        return "its content differs from the recorded digest"
    return ""


def _report_once(library: Path, problem: str) -> None:
    if library in _REPORTED:
        return
    _REPORTED.add(library)
    print(f"vlm-case: rebuilding the cached library {library}: {problem}", file=sys.stderr)


def _publish(partial: Path, library: Path) -> None:
    """Move a freshly compiled library and its record into the cache, each by one rename."""
    library.parent.mkdir(parents=True, exist_ok=True)
    tag = f"{os.getpid()}.tmp"
    staged = library.with_name(f"{library.name}.{tag}")
    staged_record = library.with_name(f"{record_path(library).name}.{tag}")
    shutil.move(str(partial), str(staged))
    staged_record.write_text(json.dumps(_fingerprint(staged)), encoding="utf-8")
    os.replace(staged, library)
    os.replace(staged_record, record_path(library))


def _compile(source: Path, library: Path, flags: tuple[str, ...], announce: str) -> None:
    compiler = find_compiler()
    if announce:
        print(f"{announce} (once; cached in {library.parent})", file=sys.stderr, flush=True)
    partial = source.with_name(library.name)
    command = [compiler, "-shared", "-fPIC", *flags, "-o", str(partial), str(source), "-lm"]
    try:
        subprocess.run(command, check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as error:
        message = error.stderr[-500:]
        raise CompileError(f"{compiler} failed on {source.name}: {message}") from None
    _publish(partial, library)


def load_compiled(
    generate: Callable[[Path], Path],
    kind: str,
    load: Callable[[Path], T],
    flags: tuple[str, ...] = ("-O2",),
    announce: str = "",
) -> T:
    """Generate C source, compile it once into the cache (verified), and load the library.

    Args:
        generate: writes the source into the folder it is given and returns the file.
        kind: the cache folder (see :func:`cache_dir`).
        load: opens the library (e.g. ``casadi.external``); a ``RuntimeError`` it raises
            means the library is unusable.
        flags: compiler flags (part of the library's name).
        announce: printed to stderr before a compilation, so a user knows why it waits.

    Raises:
        CompileError: no compiler, a failed compilation, or a library that cannot be loaded
            even when freshly built.
    """
    with tempfile.TemporaryDirectory() as scratch:
        source = generate(Path(scratch))
        digest = hashlib.sha256(source.read_bytes())
        digest.update(" ".join(flags).encode())
        library = cache_dir(kind) / f"{source.stem}_{digest.hexdigest()[:20]}.so"
        problem = library_problem(library)
        if problem:
            if problem != "missing":
                _report_once(library, problem)
            _compile(source, library, flags, announce)
        try:
            return load(library)
        except RuntimeError as error:
            _report_once(library, f"it did not load ({str(error).splitlines()[0]})")
        _compile(source, library, flags, announce)
        try:
            return load(library)
        except RuntimeError as error:
            raise CompileError(f"{library}: a freshly built library did not load") from error
