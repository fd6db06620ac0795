"""Coverage-guided fuzzing of the mask loader (``load_fitted_mask``), with atheris.

Run: ``python fuzz/fuzz_mask.py -atheris_runs=1000000`` (or ``-max_total_time=600``). Half of the inputs are
raw file bytes; the other half mutate one field of a valid mask (the generic Talk Mask placed in a box)
with values the fuzzer picks, so the checks past the JSON parser are reached too. Any exception other
than :class:`imagetalk.errors.MaskFileError` is a crash. Without atheris, ``--random N`` runs N random inputs.
"""

from __future__ import annotations

import json
import math
import os
import random
import sys
import tempfile
from pathlib import Path

_SIZE = (512, 512)
_PATH = Path(tempfile.gettempdir()) / f"fuzz_mask_{os.getpid()}.json"
_state: dict[str, object] = {}


def _valid() -> dict:
    if "valid" not in _state:
        from imagetalk.face.mask import fit_to_box, load_talk_mask, save_fitted_mask

        generic = load_talk_mask()
        save_fitted_mask(fit_to_box(generic, (150, 120, 200, 260), _SIZE), _PATH)
        _state["valid"] = json.loads(_PATH.read_text())
        _state["generic"] = generic
    return _state["valid"]


_SPECIAL = (0, -1, 1e308, -1e308, math.nan, math.inf, -math.inf, 0.5, 2**63, -(2**63), True, None, "x", [], {},
            [1, 2], [[0, 0]], 1e-320)


def _mutate(data: bytes) -> dict:
    """Change one field (or one vertex) of a valid mask, as the bytes say."""
    raw = json.loads(json.dumps(_valid()))
    keys = [*raw.keys(), "vertex", "vertex_count", "drop"]
    which = keys[data[0] % len(keys)]
    pick = data[1] if len(data) > 1 else 0
    value = _SPECIAL[pick % len(_SPECIAL)]
    if len(data) > 9 and pick % 3 == 0:
        value = int.from_bytes(data[2:10], "little", signed=True) / 2 ** (data[1] % 64)
    if which == "vertex":
        index = (data[2] if len(data) > 2 else 0) % len(raw["vertices"])
        axis = (data[3] if len(data) > 3 else 0) % 2
        raw["vertices"][index][axis] = value
    elif which == "vertex_count":
        raw["vertices"] = raw["vertices"][: (data[2] if len(data) > 2 else 0)]
    elif which == "drop":
        raw.pop(list(raw.keys())[pick % len(raw)])
    else:
        raw[which] = value
    return raw


def check(data: bytes) -> None:
    from imagetalk.errors import MaskFileError
    from imagetalk.face.mask import load_fitted_mask

    _valid()
    # Odd first byte: a one-field mutation (NaN and Infinity written as Python's json allows); else raw bytes.
    payload = json.dumps(_mutate(data[1:] or b"\0")).encode() if data and data[0] & 1 else data[1:]
    _PATH.write_bytes(payload)
    try:
        fitted = load_fitted_mask(_PATH, _state["generic"], _SIZE)
    except MaskFileError:
        return
    import numpy as np

    if not np.isfinite(fitted.vertices_px).all():
        raise AssertionError("load_fitted_mask accepted non-finite vertices")


def _random_inputs(count: int, seed: int = 0) -> None:
    rng = random.Random(seed)
    for n in range(count):
        check(rng.randbytes(rng.randrange(1, 16)))
        if n % 100000 == 0:
            print(f"{n} inputs", file=sys.stderr, flush=True)
    print(f"{count} random inputs, 0 crashes", file=sys.stderr)


def main() -> None:
    import logging

    logging.disable(logging.WARNING)  # the loader warns about clamped vertices; thousands of lines otherwise
    try:
        if len(sys.argv) >= 3 and sys.argv[1] == "--random":
            _random_inputs(int(sys.argv[2]))
            return
        import atheris

        with atheris.instrument_imports(include=["imagetalk"]):
            import imagetalk.face.mask  # noqa: F401
            import imagetalk.face.schema  # noqa: F401
        _valid()
        atheris.Setup(sys.argv, check)
        atheris.Fuzz()
    finally:
        _PATH.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
