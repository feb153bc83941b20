"""The package's import graph: layers in one order, no circles, a light NumPy path.

The layers, lowest first (a module may import its own layer and those below it, never one
above; every top-level module and package of ``vlm_case`` must be placed here):

0. foundations: validation, constants, the NumPy/CasADi maths table, workers, codegen;
1. ``vehicle``: the ego car as a model (parameters, state, tyres, axles, equations);
2. ``envelope`` (theta and the safety maths) and ``estimation`` (what the car's own sensors
   say about the road);
3. ``context``: scene labels, the mapping Phi from a context to theta, the backends, the
   asynchronous runner and the safeguard (its settings hold the estimation's section);
4. ``control`` and ``sim``: the controllers and the simulated world;
5. ``loop`` (one run stepped a control period at a time) and ``scenarios`` (the paper's facts,
   its scenario catalogue and YAML scenarios);
6. ``config``: the configuration tree, assembled from every package's ``config`` module;
7. ``episode``: one run composed from the tree, driven, stored (and the Gymnasium env);
8. ``dataset``: the rendered scene-context dataset;
9. ``experiments`` (runs, sweeps, executors, the result store) and ``perception`` (training
   and evaluating readers);
10. ``analysis``: what stored results show (metrics over runs, the paper's tables and
    figures, the report, the reproduction, plots of a run);
11. ``experiments.studies``: the studies beyond the paper (sweeps and their analyses);
12. ``cli``, then the package's entry points.

A sub-package listed on its own (``experiments.studies``) takes its own layer; every other
module takes its top-level package's.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import vlm_case

PACKAGE_ROOT = Path(vlm_case.__file__).parent

LAYER_ORDER: tuple[tuple[str, ...], ...] = (
    (
        "validation",
        "user_files",
        "outputs",
        "constants",
        "ops",
        "casadi_ops",
        "workers",
        "codegen",
        "folders",
    ),
    ("vehicle",),
    ("envelope", "estimation"),
    ("context",),
    ("control", "sim"),
    ("loop", "scenarios"),
    ("config",),
    ("episode",),
    ("dataset",),
    ("experiments", "perception"),
    ("analysis",),
    ("experiments.studies",),
    ("cli",),
    ("__main__", "__init__"),
)
"""The layers, lowest first (see the module docstring)."""

LAYERS: dict[str, int] = {name: rank for rank, names in enumerate(LAYER_ORDER) for name in names}


def _module_names() -> dict[str, Path]:
    """Every module of the package by dotted name (a package by its ``__init__``)."""
    modules: dict[str, Path] = {}
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        parts = path.relative_to(PACKAGE_ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        modules[name] = path
    return modules


MODULES = _module_names()


def _resolve(name: str) -> str | None:
    """The module an import names (``from a.b import c`` may name module ``a.b.c``)."""
    parts = name.split(".")
    while parts:
        candidate = ".".join(parts)
        if candidate in MODULES:
            return candidate
        parts.pop()
    return None


def _imports(path: Path) -> set[str]:
    """The package's modules that ``path`` imports anywhere (lazy imports included)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        for name in names:
            if name == "vlm_case" or name.startswith("vlm_case."):
                module = _resolve(name)
                if module is not None:
                    found.add(module)
    return found


def _graph() -> dict[str, set[str]]:
    """Module -> the modules it imports; importing ``a.b.c`` also runs ``a.b``'s ``__init__``,
    so each import stands for its enclosing packages too (those of the importer excepted)."""
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        targets: set[str] = set()
        for imported in _imports(path):
            parts = imported.split(".")
            for end in range(2, len(parts) + 1):
                target = ".".join(parts[:end])
                if target in MODULES and not module.startswith(target + ".") and target != module:
                    targets.add(target)
        graph[module] = targets
    return graph


def _layer(module: str) -> int:
    """The layer of a module: its longest listed prefix below ``vlm_case`` (``__init__`` for
    the package itself)."""
    parts = module.split(".")[1:] or ["__init__"]
    for end in range(len(parts), 0, -1):
        prefix = ".".join(parts[:end])
        if prefix in LAYERS:
            return LAYERS[prefix]
    raise AssertionError(f"vlm_case.{parts[0]} has no layer in LAYER_ORDER; add it")


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph[node]):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_every_module_has_a_layer() -> None:
    heads = {module.split(".")[1] for module in MODULES if "." in module}
    missing = sorted(heads - set(LAYERS))
    assert not missing, f"place these in LAYER_ORDER: {missing}"


def test_imports_flow_down_the_layers() -> None:
    violations = [
        f"{module} (layer {_layer(module)}) imports {target} (layer {_layer(target)})"
        for module, targets in _graph().items()
        for target in sorted(targets)
        if _layer(target) > _layer(module)
    ]
    assert not violations, "\n".join(violations)


def test_no_module_imports_itself_through_others() -> None:
    circles = _circles(_graph())
    assert not circles, "\n".join(" <-> ".join(circle) for circle in circles)


def test_the_circle_check_sees_a_lazy_circle() -> None:
    # The check itself: a circle closed by an import inside a function is still a circle.
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _circles(graph) == [["a", "b", "c"]]
    assert _circles({"a": {"b"}, "b": set()}) == []


def test_numpy_envelope_does_not_load_casadi() -> None:
    # The monitor path (evaluation, filter, CLI) stays light: CasADi loads only for the twin.
    code = (
        "import sys, vlm_case.envelope, vlm_case.context, vlm_case.estimation.friction, "
        "vlm_case.config, vlm_case.cli.main; print('casadi' in sys.modules)"
    )
    completed = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert completed.stdout.strip() == "False"
