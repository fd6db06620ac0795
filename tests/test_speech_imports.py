"""The speech package's modules import each other one way only: no cycle, not even through a function.

A cycle hidden in a function body (``pool.build_pool`` once imported ``registry.get_voice``, which imports
the pool) works until someone moves an import to the top of a module; then one of the two modules is half
made when the other needs it. The registry knows every backend; no backend knows the registry.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SPEECH = Path(__file__).resolve().parents[1] / "src" / "imagetalk" / "speech"
PACKAGE = "imagetalk.speech"


def module_name(path: Path) -> str:
    """``speech/pool.py`` -> ``imagetalk.speech.pool``; a package's ``__init__.py`` is the package."""
    parts = path.relative_to(SPEECH).with_suffix("").parts
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join((PACKAGE, *parts))


def modules() -> dict[str, Path]:
    # rglob, not glob: a backend split into a subpackage stays covered.
    return {module_name(path): path for path in sorted(SPEECH.rglob("*.py"))}


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The speech modules ``path`` imports anywhere in it (ast.walk sees function bodies too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: count the dots up from this module's package
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # `from imagetalk.speech import pool` imports the module pool; `from ... import get_voice` the package.
            targets = [f"{module}.{alias.name}" if f"{module}.{alias.name}" in known else module
                       for alias in node.names]
        else:
            continue
        for target in targets:
            # `import imagetalk.speech.pool` also runs the packages above it, but those are not our edges.
            while target and target not in known:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph() -> dict[str, set[str]]:
    found = modules()
    return {name: imports_of(name, path, set(found)) for name, path in found.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle as a list of module names (first == last), or None."""
    state: dict[str, int] = {}  # 1 = on the current path, 2 = done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_the_speech_modules_import_each_other_without_a_cycle():
    graph = import_graph()
    assert f"{PACKAGE}.registry" in graph and f"{PACKAGE}.pool" in graph
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_backend_knows_the_registry():
    graph = import_graph()
    for name, targets in graph.items():
        if name not in (PACKAGE, f"{PACKAGE}.registry"):
            assert f"{PACKAGE}.registry" not in targets, f"{name} imports the registry"


def test_the_cycle_finder_sees_imports_inside_functions(tmp_path, monkeypatch):
    # The check itself, on the shape of the old cycle: a top-level import one way, a function's the other.
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "registry.py").write_text("from imagetalk.speech.pool import PoolVoice\n")
    (tmp_path / "pool.py").write_text("def build():\n    from .registry import get_voice\n")
    monkeypatch.setattr(sys.modules[__name__], "SPEECH", tmp_path)
    assert find_cycle(import_graph()) == [f"{PACKAGE}.pool", f"{PACKAGE}.registry", f"{PACKAGE}.pool"]


@pytest.mark.parametrize("heavy", ["ai_edge_litert", "espeakng_loader"])
def test_importing_speech_loads_no_engine(heavy):
    # A fresh interpreter: this one has long since loaded everything.
    code = f"import sys, imagetalk.speech; sys.exit({heavy!r} in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f"import imagetalk.speech loaded {heavy}: {result.stderr[-500:]}"
