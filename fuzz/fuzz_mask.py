"""Coverage-guided fuzzing of the mask-file loader (``load_fitted_mask``), with atheris (libFuzzer).

What runs: the real loader on a real file: JSON parsing (``files.read_json``), the format and version
checks, the schema check (``face/schema.py`` against ``fitted_mask.schema.json``), vertex count, NaN and
infinity, numbers too large for a float, image size and aspect ratio (a mask saved at another resolution is
scaled), folded triangles, and moving face vertices that lie outside the image to its edge.

Meshes: the loader checks a file against the Talk Mask it is given. Most inputs use a 12-vertex patch of
the Talk Mask (face and guard vertices, 12 triangles, every vertex used), which runs every one of those
checks about seven times faster than the full 174-vertex mask (the pure-Python schema check walks every
coordinate and is most of the cost); the full mask gets one edit list in 16, and the raw seed written by
``imagetalk fit``.

The first byte of an input says how the rest becomes the file: bit 0, raw bytes (0) or edits (1); bit 1,
for raw bytes, the mesh (patch or full); bits 2-4, the image size the mask is loaded for (``_SIZES``: the
saved 512x512, other resolutions, other aspect ratios).

- raw bytes: the file as it is (seeds: the astronaut's mask from ``imagetalk fit``, the packaged Talk Mask,
  which is not a fitted mask, and two patch masks written by ``--write-seeds``);
- edits: the next byte picks a valid mask (``_PICK``: the patch or the full mask, placed in a box or fitted
  to the astronaut), then each 5 bytes are one edit: set a field, one element of ``image_size``/``base``/
  ``size``, one coordinate, a whole vertex; move a vertex; cut or extend the vertex list; drop a field.
  Values are JSON literals (``NaN``, ``Infinity``, ``1e400``, ``true``, ``"x"``, integers of up to 5000
  digits, arrays nested 4000 deep ...) or numbers near the value they replace, so every check past the
  parser is reached, not just the first.

A crash is any exception other than :class:`imagetalk.errors.MaskFileError` (numpy's ``RuntimeWarning``
included: it is turned into an error), or an accepted mask that breaks what the loader promises: the mesh's
vertex count, finite float vertices, face vertices inside the image, the mesh's triangles and none of them
folded, the image size asked for, a finite base, a positive finite size and a finite angle.

Only ``imagetalk.face.mask``, the modules of the loader (``face.mask_file``, ``face.geometry`` and
``face.schema``) and ``imagetalk.files`` are instrumented (see ``_harness.import_instrumented``); numpy and
the json module are not. The file is written to ``/dev/shm`` (memory) when there is one, and logging is off
(clamped vertices log a warning).

Run it from the repository root, one process, low priority, with the seeds in ``fuzz/corpus_mask``::

    mkdir -p /tmp/fuzzlogs/mask_corpus
    nice -n 19 python fuzz/fuzz_mask.py /tmp/fuzzlogs/mask_corpus fuzz/corpus_mask \\
        -runs=1000000 -max_len=16384 -timeout=30 -rss_limit_mb=4096 -print_final_stats=1 \\
        -artifact_prefix=fuzz/crashes/mask- > /tmp/fuzzlogs/mask.log 2>&1

Arguments go to libFuzzer (``-max_total_time=600`` instead of ``-runs``). ``-max_len`` must hold the raw
seeds (the packaged Talk Mask is 13.6 kB). On a crash libFuzzer stops and writes the input to
``fuzz/crashes/mask-crash-*``; ``python fuzz/fuzz_mask.py FILE`` replays it. Without atheris,
``python fuzz/fuzz_mask.py --random N`` runs N random edit lists through the same checks, and
``--write-seeds DIR`` writes the patch seeds again.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from pathlib import Path

import _harness

#: Image sizes the mask is loaded for: the saved one, other resolutions of it, other aspect ratios.
_SIZES = ((512, 512), (1024, 1024), (256, 256), (513, 512), (640, 480), (64, 64), (4096, 4096), (322, 390))
_BOX = (150.0, 120.0, 200.0, 260.0)
_PATCH_START, _PATCH_SIZE = 155, 12  # a guard vertex on the face's edge: the patch has face and guard vertices
_SEED = Path(__file__).resolve().parent / "corpus_mask" / "raw_astronaut_landmarks"
_DIR = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else tempfile.gettempdir()
_PATH = Path(_DIR) / f"fuzz_mask_{os.getpid()}.json"

_LITERALS = ("0", "-1", "1", "0.5", "-0.0", "2", "512", "1e308", "-1e308", "1e400", "-1e400", "1e-320", "NaN",
             "Infinity", "-Infinity", "9223372036854775808", "-9223372036854775809", "true", "false", "null",
             '"x"', '""', '"imagetalk.fitted_mask"', "[]", "{}", "[1, 2]", "[1, 2, 3]", "[0]", "[[0, 0]]",
             '["1", "2"]', "[1.5, 2]", "[NaN, 1]", "[0, 0]", "[-1, 5]", "[true, 1]", "[null, null]", '{"a": 1}')
_FIELDS = ("format", "version", "image_size", "base", "size", "angle", "source", "vertices", "extra")
_EDIT = 5
#: Which base mask an edit list starts from (by its first byte): the 12-vertex patch placed in a box (0) or
#: cut from the astronaut's mask (3), 15 times in 16; the full Talk Mask, 7 times slower to check, placed in a
#: box (1) or as 'imagetalk fit' fitted it to the astronaut (2), once in 16.
_PICK = (0, 3) * 15 + (1, 2)
_api: dict[str, object] = {}


def _patch(mask, start: int, count: int):
    """A small Talk Mask: ``count`` vertices of ``mask`` around vertex ``start`` and the triangles among them.

    The loader checks a file against the Talk Mask it is given, so a mesh of 12 vertices runs every check a
    mesh of 174 does, about seven times faster (the schema check walks every coordinate).
    """
    import numpy as np

    from imagetalk.types import TalkMask

    chosen = [start]
    while len(chosen) < count:
        touching = mask.triangles[np.isin(mask.triangles, chosen).any(axis=1)].ravel()
        chosen.extend(v for v in dict.fromkeys(touching.tolist()) if v not in chosen)
    chosen = chosen[:count]
    inside = np.isin(mask.triangles, chosen).all(axis=1)
    renumber = {old: new for new, old in enumerate(chosen)}
    triangles = np.vectorize(renumber.__getitem__)(mask.triangles[inside]).astype(np.int32)
    return TalkMask(vertices=mask.vertices[chosen], triangles=triangles, landmark_ids=mask.landmark_ids[chosen],
                    roles=mask.roles[chosen], groups={}), chosen


def _fields(fitted) -> dict:
    return {"format": "imagetalk.fitted_mask", "version": 2, "image_size": list(fitted.image_size_px),
            "base": list(fitted.base_norm), "size": list(fitted.size_norm), "angle": fitted.angle_rad,
            "source": fitted.source, "vertices": fitted.vertices_px.tolist()}


def _load() -> None:
    """Bind the functions under test and build the meshes and valid masks the inputs start from."""
    import numpy as np

    from imagetalk.errors import MaskFileError
    from imagetalk.face.mask import fit_to_box, load_fitted_mask, load_talk_mask, signed_areas
    from imagetalk.types import FittedMask

    generic = load_talk_mask()
    small, chosen = _patch(generic, _PATCH_START, _PATCH_SIZE)
    meshes = (small, generic)
    bases = [(0, _fields(fit_to_box(small, _BOX, _SIZES[0]))), (1, _fields(fit_to_box(generic, _BOX, _SIZES[0])))]
    if _SEED.exists():  # the astronaut's mask as 'imagetalk fit' wrote it (rolled, from landmarks), and its patch
        astronaut = json.loads(_SEED.read_bytes()[1:])
        bases.append((1, astronaut))
        bases.append((0, {**astronaut, "vertices": [astronaut["vertices"][i] for i in chosen]}))
    # Each base as JSON text, field by field and vertex by vertex, so an edit costs no JSON round trip;
    # "vertices" maps to None: the list is written there, unless an edit sets the whole field.
    texts = []
    for mesh, raw in bases:
        fields = {k: None if k == "vertices" else json.dumps(v) for k, v in raw.items()}
        vertices = [[json.dumps(float(x)), json.dumps(float(y))] for x, y in raw["vertices"]]
        texts.append((mesh, fields, vertices))
    _api.update(np=np, error=MaskFileError, load=load_fitted_mask, FittedMask=FittedMask, meshes=meshes,
                signed_areas=signed_areas, faces=tuple(m.roles == "face" for m in meshes), bases=texts)


def write_seeds(folder: Path) -> None:
    """Write the raw seeds of the 12-vertex patch (the full-mesh seeds are real files from 'imagetalk fit')."""
    _load()
    for pick, name in ((0, "box"), (1, "astronaut")):
        (folder / f"raw_patch_{name}").write_bytes(bytes([0]) + _edited(bytes([pick])))


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except (ValueError, OverflowError):
        return None
    return value if math.isfinite(value) else None


def _value(kind: int, a: int, b: int, current: str) -> str:
    """A JSON value text, from the edit's bytes and the text it replaces."""
    kind %= 8
    signed = int.from_bytes(bytes((a, b)), "little", signed=True)
    if kind == 0:
        return _LITERALS[(a * 256 + b) % len(_LITERALS)]
    if kind == 1:
        return str(signed)
    now = _number(current)
    if kind == 2:  # near the old value: a small step
        return json.dumps((now or 0.0) + signed / 64)
    if kind == 3:  # the old value scaled
        return json.dumps((now or 1.0) * (a - 128) / 16 * 2.0 ** (b % 16))
    if kind == 4:  # an integer of up to ~5000 digits (Python refuses more than 4300 by default)
        return ("-" if b & 1 else "") + "1" + "0" * (a * 20 + b // 2 % 20)
    if kind == 5:
        return json.dumps((a - 128) * 10.0 ** (b - 128))
    if kind == 6:
        return json.dumps(bytes((a, b)).decode("latin-1"))
    return "[" * (a * 16 + b % 16 + 1) + "]" * (a * 16 + b % 16 + 1)  # nested up to ~4000 deep


class _Literal(str):
    """``NaN``, ``Infinity`` or ``-Infinity`` as read back from a field."""


def _edited(data: bytes) -> bytes:
    """The file text of a valid mask after the edits ``data`` describes (``data[0]`` picks the mask)."""
    _, fields_0, vertices_0 = _api["bases"][_PICK[data[0] % len(_PICK)] if data else 0]
    fields: dict[str, str | None] = dict(fields_0)
    vertices: list[list[str] | str] = [list(v) for v in vertices_0]
    for start in range(1, len(data) - _EDIT + 1, _EDIT):
        op, n, kind, a, b = data[start : start + _EDIT]
        action = op % 7
        if action == 0:  # a whole field
            key = _FIELDS[n % len(_FIELDS)]
            fields[key] = _value(kind, a, b, fields.get(key) or "0")  # for "vertices": the whole list
        elif action == 1:  # one element of a pair
            key = ("image_size", "base", "size")[n % 3]
            try:  # NaN and Infinity stay as they were written
                items = json.loads(fields.get(key) or "[]", parse_constant=_Literal)
            except (ValueError, RecursionError):
                items = []
            items = items if isinstance(items, list) else []
            slot = n // 3 % 3
            texts = [str(v) if isinstance(v, _Literal) else json.dumps(v) for v in items]
            while len(texts) <= slot:
                texts.append("0")
            texts[slot] = _value(kind, a, b, texts[slot])
            fields[key] = "[" + ", ".join(texts) + "]"
        elif action == 2 and vertices and isinstance(vertices[n % len(vertices)], list):  # one coordinate
            vertex = vertices[n % len(vertices)]
            vertex[kind & 1] = _value(kind >> 1, a, b, vertex[kind & 1])
        elif action == 3 and vertices:  # a whole vertex
            vertices[n % len(vertices)] = _value(kind, a, b, "0")
        elif action == 4 and vertices and isinstance(vertices[n % len(vertices)], list):  # move a vertex
            vertex = vertices[n % len(vertices)]
            scale = 2.0 ** (kind % 16 - 6)
            for axis, step in ((0, a - 128), (1, b - 128)):
                old = _number(vertex[axis])
                if old is not None:
                    vertex[axis] = json.dumps(old + step * scale)
        elif action == 5:  # cut or extend the list
            count = (n + (kind & 1) * 256) % (2 * len(vertices_0) + 2)
            vertices = vertices[:count] + [list(vertices_0[0]) for _ in range(count - len(vertices))]
        else:  # drop a field
            fields.pop(_FIELDS[n % len(_FIELDS)], None)
    listing = fields.get("vertices") or "[" + ", ".join(
        v if isinstance(v, str) else f"[{v[0]}, {v[1]}]" for v in vertices) + "]"
    parts = [f'"{k}": {listing if k == "vertices" else v}' for k, v in fields.items()]
    return ("{" + ", ".join(parts) + "}").encode()


def _check_result(fitted: object, mesh: int, size: tuple[int, int], payload: bytes) -> None:
    np = _api["np"]
    generic = _api["meshes"][mesh]
    where = f"for the {size[0]}x{size[1]} image and the file {payload[:200]!r}..."
    if not isinstance(fitted, _api["FittedMask"]):
        raise AssertionError(f"load_fitted_mask returned {type(fitted).__name__} {where}")
    vertices = fitted.vertices_px
    if not isinstance(vertices, np.ndarray) or vertices.shape != generic.vertices.shape or vertices.dtype != float:
        raise AssertionError(f"vertices of shape {getattr(vertices, 'shape', None)} {where}")
    if not np.isfinite(vertices).all():
        raise AssertionError(f"accepted non-finite vertices {where}")
    width, height = size
    face = vertices[_api["faces"][mesh]]
    if (face < 0).any() or (face[:, 0] > width - 1).any() or (face[:, 1] > height - 1).any():
        raise AssertionError(f"face vertices outside the image {where}")
    if fitted.triangles is not generic.triangles and not np.array_equal(fitted.triangles, generic.triangles):
        raise AssertionError(f"triangles differ from the Talk Mask's {where}")
    with np.errstate(all="ignore"):
        areas = _api["signed_areas"](vertices, generic.triangles)
    if (areas < -1e-6 * width * height).any():
        raise AssertionError(f"accepted {int((areas < -1e-6 * width * height).sum())} folded triangles {where}")
    if tuple(fitted.image_size_px) != size:
        raise AssertionError(f"image size {fitted.image_size_px} {where}")
    numbers = (*fitted.base_norm, *fitted.size_norm, fitted.angle_rad)
    if not all(isinstance(v, float) and math.isfinite(v) for v in numbers) or min(fitted.size_norm) <= 0:
        raise AssertionError(f"base {fitted.base_norm}, size {fitted.size_norm}, angle {fitted.angle_rad} {where}")


def check(data: bytes) -> None:
    """One input. ``data[0]``: bit 0 raw bytes (0) or edits (1); bit 1 the mesh for raw bytes (the 12-vertex
    patch or the full Talk Mask; edits take their base mask's); bits 2-4 the image size. The rest: the file."""
    if not _api:
        _load()
    if not data:
        return
    size = _SIZES[(data[0] >> 2) % len(_SIZES)]
    if data[0] & 1:
        mesh = _api["bases"][_PICK[data[1] % len(_PICK)] if len(data) > 1 else 0][0]
        payload = _edited(data[1:])
    else:
        mesh = (data[0] >> 1) & 1
        payload = data[1:]
    _PATH.write_bytes(payload)
    try:
        fitted = _api["load"](_PATH, _api["meshes"][mesh], size)
    except _api["error"]:
        return
    finally:  # libFuzzer ends the process with exit(), past any finally block in main()
        _PATH.unlink(missing_ok=True)
    _check_result(fitted, mesh, size, payload)


def _random_input(rng) -> bytes:
    return bytes([rng.randrange(256) | 1]) + rng.randbytes(1 + _EDIT * rng.randrange(4))


def main() -> None:
    import logging
    import warnings

    logging.disable(logging.CRITICAL)
    warnings.simplefilter("error", RuntimeWarning)  # numpy's overflow warnings are crashes too (a 2-line print)
    try:
        if len(sys.argv) == 3 and sys.argv[1] == "--write-seeds":
            write_seeds(Path(sys.argv[2]))
            return
        if len(sys.argv) >= 3 and sys.argv[1] == "--random":
            _harness.random_inputs(check, int(sys.argv[2]), _random_input)
            return
        import atheris

        _harness.import_instrumented(("imagetalk.face.mask", "imagetalk.face.mask_file", "imagetalk.face.geometry",
                                      "imagetalk.face.schema", "imagetalk.files"), ("imagetalk.face.mask",))
        _load()
        atheris.Setup(sys.argv, check)
        atheris.Fuzz()
    finally:
        _PATH.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
