"""The package layers import one way only: a lower stage never imports a higher one."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import vlm_case

PACKAGE_ROOT = Path(vlm_case.__file__).parent

LAYERS: dict[str, int] = {
    "validation": 0,
    "workers": 0,
    "codegen": 0,
    "context": 1,
    "envelope": 2,
    "control": 3,
    "sim": 3,
    # The run's configuration tree sits with the loop that composes a run from it: it holds
    # the sections of every lower stage, and the loop's composition reads it.
    "config": 4,
    "loop": 4,
    "dataset": 4,
    "experiments": 5,
    "perception": 5,
    "analysis": 6,
    "cli": 8,
    "__main__": 9,
    "__init__": 9,
}
"""Rank of each top-level module or sub-package (SPEC / STYLE: context -> envelope -> ...)."""


def _layer(module: str) -> int:
    head = module.split(".")[0]
    assert head in LAYERS, f"vlm_case.{head} has no layer in this test; add it"
    return LAYERS[head]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vlm_case."):
            found.add(node.module.removeprefix("vlm_case."))
        elif isinstance(node, ast.Import):
            found.update(
                alias.name.removeprefix("vlm_case.")
                for alias in node.names
                if alias.name.startswith("vlm_case.")
            )
    return found


def test_imports_flow_down_the_pipeline() -> None:
    violations = []
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        relative = path.relative_to(PACKAGE_ROOT).with_suffix("")
        owner = relative.parts[0]
        for imported in _imports(path):
            if _layer(imported) > _layer(owner):
                violations.append(f"{'/'.join(relative.parts)} imports vlm_case.{imported}")
    assert not violations, "\n".join(violations)


def test_numpy_envelope_does_not_load_casadi() -> None:
    # The monitor path (evaluation, filter, CLI) stays light: CasADi loads only for the twin.
    code = (
        "import sys, vlm_case.envelope, vlm_case.context, vlm_case.cli.main; "
        "print('casadi' in sys.modules)"
    )
    completed = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert completed.stdout.strip() == "False"
