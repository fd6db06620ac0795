"""Dependencies point one way: front ends -> pipeline -> stages -> types, errors and data.

Stages never import each other, so each can be understood, tested and replaced alone.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "imagetalk"
STAGES = {"text", "speech", "animate", "face", "render", "media"}
SHARED = {"types", "errors", "files", "options"}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return {name for name in names if name.startswith("imagetalk")}


def test_stages_import_only_shared_types_and_errors():
    for stage in STAGES:
        for path in (PACKAGE / stage).rglob("*.py"):
            for name in imported_modules(path):
                parts = name.split(".")
                if len(parts) < 2:
                    raise AssertionError(f"{path.relative_to(PACKAGE)} imports the whole package")
                other = parts[1]
                assert other == stage or other in SHARED, f"{path.relative_to(PACKAGE)} imports {name}"


def test_shared_types_import_nothing_of_ours():
    for name in SHARED:
        assert imported_modules(PACKAGE / f"{name}.py") <= {"imagetalk.errors"}
