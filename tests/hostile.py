"""Helpers for the tests that feed the tool hostile files and folders."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path


def snapshot(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (itself included) by relative path: a file's digest, a
    folder's or a link's kind; what the tool must leave as it found it."""
    found: dict[str, str] = {}
    for path in sorted([root, *root.rglob("*")]):
        name = path.relative_to(root).as_posix()
        if path.is_symlink():
            found[name] = f"link to {path.readlink()}"
        elif path.is_dir():
            found[name] = "folder"
        else:
            found[name] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


@dataclass(frozen=True)
class Ran:
    """A finished ``vlm-case`` process: exit code, output, wall time and peak memory."""

    code: int
    out: str
    err: str
    seconds: float
    peak_mib: float


def run_cli(
    args: list[str | bytes], cwd: Path, timeout_s: float = 60.0, env: dict[str, str] | None = None
) -> Ran:
    """Run ``python -m vlm_case ARGS`` in a process of its own; fail the test if it is still
    running after ``timeout_s`` (it is killed). Its peak resident memory is the child's own
    high-water mark (``VmHWM``, read while it runs): ``wait4``'s ``ru_maxrss`` would not do, as
    Linux carries the forking process's peak over into the child at ``exec``."""
    command: list[str | bytes] = [sys.executable, "-m", "vlm_case", *args]
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.monotonic()
        process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=out, stderr=err, cwd=cwd, env=env
        )
        peak_kib = 0
        while True:
            peak_kib = max(peak_kib, _high_water_kib(process.pid))
            pid, status, _ = os.wait4(process.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() - start > timeout_s:
                process.kill()
                os.wait4(process.pid, 0)
                process.returncode = -9
                raise AssertionError(f"no answer after {timeout_s:g} s: {args}")
            time.sleep(0.02)
        seconds = time.monotonic() - start
        process.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Ran(
            process.returncode,
            out.read().decode("utf-8", "replace"),
            err.read().decode("utf-8", "replace"),
            seconds,
            peak_kib / 1024.0,
        )


def _high_water_kib(pid: int) -> int:
    """The peak resident memory of a running process so far (0 once it has exited)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0
    for line in status.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return 0


def assert_refused(ran: Ran, *named: str, code: int = 2, max_mib: float = 1024.0) -> None:
    """A hostile input refused as it should be: the exit code, one line on stderr naming
    each of ``named``, no traceback, in bounded memory."""
    lines = ran.err.strip().splitlines()
    assert ran.code == code, ran.err[-2000:]
    assert len(lines) == 1, ran.err[-2000:]
    assert "Traceback" not in ran.err
    for name in named:
        assert name in lines[0], lines[0]
    assert ran.peak_mib < max_mib, f"{ran.peak_mib:.0f} MiB"
