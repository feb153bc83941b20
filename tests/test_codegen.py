"""The compile cache shared by the plant and the MPC."""

from __future__ import annotations

import warnings
from pathlib import Path

import casadi as ca
import pytest

from vlm_case import codegen
from vlm_case.codegen import CompileError, CompileMode, compile_cached
from vlm_case.control.mpc.config import MpcConfig
from vlm_case.control.mpc.problem import build_problem
from vlm_case.envelope.params import EnvelopeConfig


def _square_source(folder: Path) -> Path:
    x = ca.SX.sym("x")
    generator = ca.CodeGenerator("square.c", {"with_header": False})
    generator.add(ca.Function("square", [x], [x**2]))
    generator.generate(f"{folder}/")
    return folder / "square.c"


def test_a_library_is_compiled_once_and_loads(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))
    first = compile_cached(_square_source, "test")
    built = first.stat().st_mtime_ns
    second = compile_cached(_square_source, "test")
    assert second == first
    assert second.stat().st_mtime_ns == built  # not rebuilt
    assert first.parent == tmp_path / "test"
    assert float(ca.external("square", str(first))(3.0)) == 9.0
    assert compile_cached(_square_source, "test", ("-O0",)) != first  # flags are in the key


def test_a_compiler_error_names_the_source(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(codegen.CACHE_ENV, str(tmp_path))

    def broken(folder: Path) -> Path:
        source = folder / "broken.c"
        source.write_text("this is not C\n")
        return source

    with pytest.raises(CompileError, match=r"broken\.c"):
        compile_cached(broken, "test")
    assert not list(tmp_path.rglob("*.so"))  # nothing half-built is left in the cache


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
