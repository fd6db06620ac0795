"""The README's claims about the code's shape, checked from the source.

Dependencies point one way: front ends -> composition -> stages -> shared types, errors and data.

* Stages (text, speech, animate, face, render, media) never import each other, so each can be
  understood, tested and replaced alone.
* The composition layer (``pipeline``, ``view``, ``drawing``, ``framing``, ``recorded``, ``settings``, ``streamed``,
  ``footprint``) is the only place where stages meet.
* Front ends (``cli``, ``live``, ``web``, ``batch``, and ``say_command``, which the CLI and the batch runner
  share) call only the composition layer and the shared modules.
* No source file is over 500 lines and no function over 80, unless numba forces one kernel to stay
  whole (it says why in a comment).

Every import counts: at the top, inside functions, and relative ones.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "imagetalk"
STAGES = {"text", "speech", "animate", "face", "render", "media"}
SHARED = {"types", "errors", "files", "options"}
COMPOSITION = {"pipeline", "view", "drawing", "framing", "settings", "recorded", "streamed", "footprint"}
FRONT_ENDS = {"cli", "live", "web", "say_command", "batch"}
#: The CLI starts the other front ends (``imagetalk play``, ``imagetalk serve``, ``imagetalk batch``) and reads the
#: say command's options from ``say_command``; a batch job is one say job (``say_command.run_say``).
LAUNCHES = {"cli": {"live", "web", "batch", "say_command"}, "batch": {"say_command"}}
MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str) -> bool:
    return (PACKAGE / name).is_dir() or (PACKAGE / f"{name}.py").is_file()


def imported_modules(path: Path) -> set[str]:
    """Every ``imagetalk`` module ``path`` imports, anywhere in the file, relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = _module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package[: len(package) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            # ``from imagetalk import pipeline`` imports the module imagetalk.pipeline; ``__version__`` is the package.
            names.update(f"{base}.{alias.name}" if base == "imagetalk" and _is_module(alias.name) else base
                         for alias in node.names)
    return {name for name in names if name == "imagetalk" or name.startswith("imagetalk.")}


def _layer(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def _sources(*tops: str) -> list[Path]:
    paths: list[Path] = []
    for top in tops:
        folder = PACKAGE / top
        paths += sorted(folder.rglob("*.py")) if folder.is_dir() else [PACKAGE / f"{top}.py"]
    return paths


def test_the_import_checker_sees_every_kind_of_import(tmp_path):
    sample = PACKAGE / "web" / "_probe_for_test.py"
    sample.write_text("from . import codec\nfrom ..face import mask\n\ndef f():\n    import imagetalk.render.warp\n"
                      "    from imagetalk import pipeline\n", encoding="utf-8")
    try:
        assert imported_modules(sample) == {"imagetalk.web", "imagetalk.face", "imagetalk.render.warp",
                                            "imagetalk.pipeline"}
    finally:
        sample.unlink()


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_stages_import_only_themselves_and_shared_modules(stage):
    for path in _sources(stage):
        for name in imported_modules(path):
            other = _layer(name)
            assert other == stage or other in SHARED, f"{path.relative_to(PACKAGE)} imports {name}"


def test_shared_modules_import_nothing_but_errors():
    for name in SHARED:
        assert imported_modules(PACKAGE / f"{name}.py") <= {"imagetalk.errors"}


def test_composition_never_imports_a_front_end():
    for path in _sources(*COMPOSITION):
        for name in imported_modules(path):
            assert _layer(name) not in FRONT_ENDS, f"{path.relative_to(PACKAGE)} imports {name}"


@pytest.mark.parametrize("front_end", sorted(FRONT_ENDS))
def test_front_ends_call_only_the_composition_layer(front_end):
    # "" is the package itself (``from imagetalk import __version__``).
    allowed = COMPOSITION | SHARED | {front_end, ""} | LAUNCHES.get(front_end, set())
    for path in _sources(front_end):
        for name in imported_modules(path):
            assert _layer(name) in allowed, f"{path.relative_to(PACKAGE)} imports {name}"


def _numba_kernel(node: ast.FunctionDef, lines: list[str]) -> bool:
    """A numba kernel that says, in a comment, why it stays one function."""
    decorated = any("jit" in ast.unparse(decorator) for decorator in node.decorator_list)
    first = node.decorator_list[0].lineno if node.decorator_list else node.lineno
    said = any("#" in line and "numba" in line.split("#", 1)[1] for line in lines[first - 3: node.end_lineno])
    return decorated and said


def test_no_long_files_or_functions():
    too_long: list[str] = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        lines = text.splitlines()
        name = path.relative_to(PACKAGE)
        if len(lines) > MAX_FILE_LINES:
            too_long.append(f"{name}: {len(lines)} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES and not _numba_kernel(node, lines):
                    too_long.append(f"{name}:{node.lineno} {node.name}: {length} lines")
    assert not too_long, "split these: " + "; ".join(too_long)
