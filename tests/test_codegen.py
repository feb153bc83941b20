"""The compile cache shared by the plant and the MPC."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import pytest

from vlm_case import codegen
from vlm_case.codegen import CompileError, CompileMode, library_problem, load_compiled
from vlm_case.control.mpc.config import MpcConfig
from vlm_case.control.mpc.problem import build_problem
from vlm_case.envelope.config import EnvelopeConfig


def _square_source(folder: Path) -> Path:
    x = ca.SX.sym("x")
    generator = ca.CodeGenerator("square.c", {"with_header": False})
    generator.add(ca.Function("square", [x], [x**2]))
    generator.generate(f"{folder}/")
    return folder / "square.c"


def _load_square(library: Path) -> ca.Function:
    return ca.external("square", str(library))


def _library(folder: Path) -> Path:
    (library,) = folder.glob("*.so")
    return library


def test_a_library_is_compiled_once_and_loads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    square = load_compiled(_square_source, "test", _load_square)
    assert float(square(3.0)) == 9.0
    library = _library(tmp_path / "test")
    built = library.stat().st_mtime_ns
    assert library_problem(library) == ""
    load_compiled(_square_source, "test", _load_square)
    assert library.stat().st_mtime_ns == built  # not rebuilt
    load_compiled(_square_source, "test", _load_square, ("-O0",))
    assert len(list((tmp_path / "test").glob("*.so"))) == 2  # flags are in the key


def test_a_compiler_error_names_the_source(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))

    def broken(folder: Path) -> Path:
        source = folder / "broken.c"
        source.write_text("this is not C\n")
        return source

    with pytest.raises(CompileError, match=r"broken\.c"):
        load_compiled(broken, "test", _load_square)
    assert not list(tmp_path.rglob("*.so"))  # nothing half-built is left in the cache


def _truncate(library: Path) -> None:
    with library.open("r+b") as stream:
        stream.truncate(1000)


def _scribble(library: Path) -> None:
    size = library.stat().st_size
    library.write_bytes(bytes(range(256)) * (size // 256) + b"\0" * (size % 256))


@pytest.mark.parametrize(
    "damage", [_truncate, _scribble, lambda p: codegen.record_path(p).unlink()]
)
def test_a_damaged_library_is_rebuilt_and_said_so_once(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    damage: Callable[[Path], None],
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    load_compiled(_square_source, "test", _load_square)
    library = _library(tmp_path / "test")
    damage(library)
    assert library_problem(library) != ""
    capsys.readouterr()
    for _ in range(2):
        assert float(load_compiled(_square_source, "test", _load_square)(4.0)) == 16.0
    assert library_problem(library) == ""
    err = capsys.readouterr().err
    assert err.count("rebuilding the cached library") <= 1


def test_a_library_that_will_not_load_is_rebuilt_once_then_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    attempts: list[Path] = []

    def refuse(library: Path) -> ca.Function:
        attempts.append(library)
        raise RuntimeError("dlopen failed")

    with pytest.raises(CompileError, match="did not load"):
        load_compiled(_square_source, "test", refuse)
    assert len(attempts) == 2


def test_a_truncated_plant_library_does_not_kill_a_run(tmp_path: Path) -> None:
    # Loading a truncated shared library used to end every later run with SIGBUS (exit 135).
    environment = {**os.environ, codegen.CACHE_ENV: str(tmp_path)}
    command = [
        sys.executable,
        "-m",
        "vlm_case",
        "run",
        "--town",
        "town03",
        "--scenario",
        "N1",
        "--speed-kph",
        "40",
        "--json",
    ]
    first = subprocess.run(
        [*command, "--out", str(tmp_path / "a")],
        env=environment,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert first.returncode == 0, first.stderr
    (library,) = (tmp_path / "plants").glob("*.so")
    _truncate(library)
    second = subprocess.run(
        [*command, "--out", str(tmp_path / "b")],
        env=environment,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert second.returncode == 0, second.stderr
    assert "rebuilding the cached library" in second.stderr
    assert json.loads(second.stdout.splitlines()[-1])["outcome"] == "success"


def test_without_a_compiler_the_mpc_runs_interpreted_or_refuses(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))  # empty cache: it must compile

    def no_compiler() -> str:
        raise CompileError("no C compiler found (set CC or install gcc)")

    monkeypatch.setattr(codegen, "find_compiler", no_compiler)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = build_problem(MpcConfig(horizon_steps=5), EnvelopeConfig(), use_envelope=True)
    assert not problem.compiled
    assert any("interpreted" in str(warning.message) for warning in caught)
    with pytest.raises(CompileError, match="no C compiler"):
        build_problem(
            MpcConfig(horizon_steps=5, compile_mode=CompileMode.COMPILED),
            EnvelopeConfig(),
            use_envelope=True,
        )


def test_a_garbage_mpc_library_is_rebuilt(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    config, envelope = MpcConfig(horizon_steps=5), EnvelopeConfig()
    assert build_problem(config, envelope, use_envelope=True).compiled
    library = _library(tmp_path / "mpc")
    _scribble(library)
    rebuilt = build_problem(config, envelope, use_envelope=True)
    assert rebuilt.compiled
    assert library_problem(library) == ""
