"""Compiling CasADi functions to cached shared libraries with the system C compiler.

The plant's integrator and the MPC's NLP functions run several times faster compiled than in
CasADi's virtual machine. :func:`compile_cached` generates the C source, names the library
after the SHA-256 of that source and the compiler flags, and compiles it only when no such
library is in the cache yet (``$VLM_CASE_CACHE_DIR`` or ``~/.cache/vlm-case``). Several
processes may compile the same library at once: each writes its own file and renames it into
place, so none ever loads half a library.
"""

from __future__ import annotations

import enum
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

CACHE_ENV = "VLM_CASE_CACHE_DIR"
"""Environment variable naming the cache directory for compiled libraries."""


class CompileMode(enum.StrEnum):
    """Whether CasADi functions are compiled to C."""

    AUTO = "auto"  # compile when a C compiler is found, else interpret (with a warning)
    COMPILED = "compiled"  # compile or raise
    INTERPRETED = "interpreted"  # CasADi's virtual machine only


class CompileError(OSError):
    """No C compiler, or the compiler failed."""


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


def compile_cached(
    generate: Callable[[Path], Path],
    kind: str,
    flags: tuple[str, ...] = ("-O2",),
    announce: str = "",
) -> Path:
    """Generate C source into a scratch folder, then compile it once into the cache.

    Args:
        generate: writes the source into the folder it is given and returns the file.
        kind: the cache folder (see :func:`cache_dir`).
        flags: compiler flags (part of the library's name).
        announce: printed to stderr before a compilation, so a user knows why it waits.

    Returns:
        The shared library's path.
    """
    with tempfile.TemporaryDirectory() as scratch:
        source = generate(Path(scratch))
        digest = hashlib.sha256(source.read_bytes())
        digest.update(" ".join(flags).encode())
        library = cache_dir(kind) / f"{source.stem}_{digest.hexdigest()[:20]}.so"
        if library.exists():
            return library
        compiler = find_compiler()
        if announce:
            print(f"{announce} (once; cached in {library.parent})", file=sys.stderr, flush=True)
        partial = Path(scratch) / library.name
        command = [compiler, "-shared", "-fPIC", *flags, "-o", str(partial), str(source), "-lm"]
        try:
            subprocess.run(command, check=True, capture_output=True, text=True)
        except subprocess.CalledProcessError as error:
            message = error.stderr[-500:]
            raise CompileError(f"{compiler} failed on {source.name}: {message}") from None
        library.parent.mkdir(parents=True, exist_ok=True)
        # Move next to the target first, then rename: concurrent runs never see half a file.
        staging = library.with_name(f"{library.name}.{os.getpid()}.tmp")
        shutil.move(str(partial), str(staging))
        os.replace(staging, library)
    return library
