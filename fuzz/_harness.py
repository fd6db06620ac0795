"""What both fuzz scripts share: instrumenting only the modules under test, and the plain random mode."""

from __future__ import annotations

import importlib.util
import os
import pkgutil
import random
import sys
from collections.abc import Callable, Iterator


def _module_names(package: str, paths: list[str] | None = None) -> Iterator[str]:
    """Every module of ``package``, found on disk without importing (and so running) any of them."""
    if paths is None:  # find_spec of a top-level name does not import it (of a submodule, it would)
        spec = importlib.util.find_spec(package)
        if spec is None or spec.submodule_search_locations is None:
            raise SystemExit(f"cannot find the package {package!r}; install imagetalk (pip install -e .)")
        paths = list(spec.submodule_search_locations)
    yield package
    for info in pkgutil.iter_modules(paths, prefix=package + "."):
        if info.ispkg:
            yield from _module_names(info.name, [os.path.join(info.module_finder.path, info.name.rsplit(".")[-1])])
        else:
            yield info.name


def import_instrumented(targets: tuple[str, ...], imports: tuple[str, ...]) -> None:
    """Import ``imports`` with atheris coverage in the modules named by ``targets`` (and their submodules) only.

    ``atheris.instrument_imports(include=...)`` works on whole top-level packages: ``include=["imagetalk"]``
    instruments every module of Image Talk (the pipeline, renderer, web app ...) that ``import imagetalk``
    drags in. The others are excluded here by name, so only the code under test pays for instrumentation,
    and libFuzzer's coverage figures count only its edges. numpy, pypinyin, jieba and the standard library
    are never instrumented.
    """
    import atheris

    if "imagetalk" in sys.modules:
        raise SystemExit("imagetalk was imported before instrumentation; import it only through this function")

    def wanted(name: str) -> bool:
        return any(name == t or name.startswith(t + ".") for t in targets)

    others = [name for name in _module_names("imagetalk") if not wanted(name)]
    with atheris.instrument_imports(include=["imagetalk"], exclude=others):
        for name in imports:
            importlib.import_module(name)


def random_inputs(check: Callable[[bytes], None], count: int, make: Callable[[random.Random], bytes],
                  seed: int = 0) -> None:
    """Without atheris: ``count`` inputs from ``make``, through ``check``; the first exception propagates."""
    rng = random.Random(seed)
    for n in range(count):
        check(make(rng))
        if n % 100000 == 0:
            print(f"{n} inputs", file=sys.stderr, flush=True)
    print(f"{count} random inputs, 0 crashes", file=sys.stderr)
