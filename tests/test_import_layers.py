"""The import layering: native below steering and planning, no cycle through the core layers.

``cbf_ompl/__init__`` imports nearly everything, in one order, so an import
cycle only bites when a subpackage is imported first by someone else (a
worker process, a test, a user's script). These tests import each subpackage
alone, with the package root stubbed so that its ``__init__`` does not run
first, and read the import statements themselves.
"""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

import cbf_ompl

ROOT = pathlib.Path(cbf_ompl.__file__).parent
SUBPACKAGES = sorted(p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file())
#: The layers whose modules import one another: planning and ompl_edge above steering above native.
CORE = ("native", "steering", "planning", "ompl_edge")
#: What each layer may import at all (besides exceptions, _logging, geometry, robots, qp).
BELOW = {
    "native": set(),
    "steering": {"native"},
    "planning": {"native", "steering", "ompl_edge"},
    "ompl_edge": {"steering", "planning"},
}

_ALONE = """
import importlib, importlib.util, pkgutil, sys, types
spec = importlib.util.find_spec("cbf_ompl")
root = types.ModuleType("cbf_ompl")
root.__path__ = list(spec.submodule_search_locations)
sys.modules["cbf_ompl"] = root  # cbf_ompl/__init__ does not run
sub = importlib.import_module("cbf_ompl." + sys.argv[1])
for info in pkgutil.walk_packages(sub.__path__, sub.__name__ + "."):
    if not info.name.endswith("__main__"):
        importlib.import_module(info.name)
"""


def _modules(sub: str) -> list[pathlib.Path]:
    return sorted(p for p in (ROOT / sub).rglob("*.py"))


def _import_nodes(tree: ast.AST, in_function: bool = False) -> list[tuple[ast.ImportFrom, bool]]:
    """Every ``from ... import`` with whether it runs inside a function (``if TYPE_CHECKING`` blocks skipped)."""
    found = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            continue
        if isinstance(node, ast.ImportFrom):
            found.append((node, in_function))
        nested = in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        found.extend(_import_nodes(node, nested))
    return found


def _imports(path: pathlib.Path, top_level: bool) -> list[str]:
    """The ``cbf_ompl`` subpackages that ``path`` imports (at module level, or inside functions)."""
    package = path.relative_to(ROOT.parent).with_suffix("").parts[:-1]
    found = []
    for node, in_function in _import_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if in_function == top_level:
            continue
        if node.level:
            parts = list(package[: len(package) - node.level + 1]) + (node.module.split(".") if node.module else [])
        else:
            parts = (node.module or "").split(".")
        if parts[0] == "cbf_ompl" and len(parts) > 1:
            found.append(parts[1])
    return found


@pytest.mark.parametrize("sub", SUBPACKAGES)
def test_each_subpackage_imports_alone(sub: str) -> None:
    run = subprocess.run([sys.executable, "-c", _ALONE, sub], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]


@pytest.mark.parametrize("layer", CORE)
def test_core_layers_import_only_below(layer: str) -> None:
    # native imported planning and steering (planner_loop) while both import native: the cycle.
    allowed = BELOW[layer] | {layer, "exceptions", "_logging", "geometry", "robots", "qp"}
    bad = {
        f"{path.relative_to(ROOT)} -> {target}"
        for path in _modules(layer)
        for target in _imports(path, top_level=True)
        if target not in allowed
    }
    assert not bad


@pytest.mark.parametrize("layer", CORE)
def test_no_function_level_imports_between_core_layers(layer: str) -> None:
    # Imports hidden inside functions were how the cycle was dodged (ompl_edge.simplify imported the planner lazily).
    lazy = {
        f"{path.relative_to(ROOT)} -> {target}"
        for path in _modules(layer)
        for target in _imports(path, top_level=False)
        if target in CORE
    }
    assert not lazy
