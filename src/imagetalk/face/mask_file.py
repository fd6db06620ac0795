"""Fitted mask files: writing one, and reading one back onto an image (possibly at another resolution).

The format is described by ``imagetalk/data/fitted_mask.schema.json``. A file
is untrusted input: every field is checked, and a mask that would fold its
triangles or lie off the image is refused with a message naming the field.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from imagetalk.errors import MaskFileError
from imagetalk.face.geometry import _clamp_face, folded_triangles
from imagetalk.face.schema import load_schema, schema_errors
from imagetalk.files import atomic_path, read_json
from imagetalk.types import FittedMask, Iris, TalkMask

__all__ = ["save_fitted_mask", "load_fitted_mask"]

_FITTED_FORMAT = "imagetalk.fitted_mask"
_FITTED_VERSION = 2
_FITTED_SCHEMA = "fitted_mask.schema.json"


def save_fitted_mask(fitted: FittedMask, path: str | os.PathLike[str]) -> None:
    """Write a fitted mask as JSON, atomically (a temporary file, then a rename).

    The format is described by ``imagetalk/data/fitted_mask.schema.json``:
    vertices in pixels of ``image_size`` (written with every digit, so a
    mask read back on the same image is exactly the one saved), and the face
    box's base and size in normalized image coordinates (paper Figure 2), and the irises when the mask
    has them (read back as ``source="file"``, so they are kept instead of found again), and the face's own
    depth when it has one.
    """
    width, height = fitted.image_size_px
    payload = {
        "format": _FITTED_FORMAT,
        "version": _FITTED_VERSION,
        "image_size": [int(width), int(height)],
        "base": [float(v) for v in fitted.base_norm],
        "size": [float(v) for v in fitted.size_norm],
        "angle": float(fitted.angle_rad),
        "source": fitted.source,
        "vertices": np.asarray(fitted.vertices_px, dtype=np.float64).tolist(),
    }
    if fitted.irises:
        payload["irises"] = [None if iris is None else {"centre": [float(v) for v in iris.centre_px],
                                                        "radius": float(iris.radius_px)}
                             for iris in fitted.irises]
    if fitted.depth_px is not None:
        payload["depth"] = np.asarray(fitted.depth_px, dtype=np.float64).tolist()
    if fitted.voice:
        payload["voice"] = fitted.voice
    with atomic_path(path) as temp:
        temp.write_text(json.dumps(payload, indent=None, allow_nan=False) + "\n", encoding="utf-8")


def _floats(value: object, field: str, name: str, again: str) -> np.ndarray:
    """A field's numbers as floats; MaskFileError for an integer beyond the float range (JSON allows any)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except OverflowError:
        raise MaskFileError(f"mask file {name!r} has a number too large to be a coordinate (field {field!r}); "
                            f"{again}") from None


def _pixels(count: int) -> str:
    """An image side for a message; a side of hundreds of digits is not printed in full."""
    digits = str(count)
    return digits if len(digits) <= 9 else f"{digits[:3]}...({len(digits)} digits)"


def load_fitted_mask(path: str | os.PathLike[str], mask: TalkMask, image_size: tuple[int, int]) -> FittedMask:
    """Read a mask written by :func:`save_fitted_mask` and place it on an image of ``image_size``.

    The file is checked against ``fitted_mask.schema.json``. A mask saved for
    the same image at another resolution is scaled to ``image_size``. Face
    vertices outside the image are moved to its edge, with a warning.

    Raises
    ------
    MaskFileError
        If the file is missing, not JSON, of another format or version, or a
        field is missing or malformed (the message names the field), or its
        vertices do not match the Talk Mask or fold triangles.
    """
    name = str(path)
    again = "fit the face again with 'imagetalk fit'"
    raw = read_json(path, MaskFileError, "mask file", "make one with 'imagetalk fit IMAGE -o MASK.json'", again)
    if not isinstance(raw, dict) or raw.get("format") != _FITTED_FORMAT:
        raise MaskFileError(f"{name!r} is not an Image Talk mask file (field 'format'); make one with "
                            "'imagetalk fit'")
    if raw.get("version") != _FITTED_VERSION:
        raise MaskFileError(f"mask file {name!r} has version {raw.get('version')!r} (field 'version'), this "
                            f"Image Talk reads version {_FITTED_VERSION}; {again}")
    problems = list(schema_errors(raw, load_schema(_FITTED_SCHEMA)))
    if problems:
        field_name, problem = problems[0]
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise MaskFileError(f"mask file {name!r} lacks or mangles the field {field_name!r}: it {problem}{more}; "
                            f"{again}")
    vertices = _floats(raw["vertices"], "vertices", name, again)
    if vertices.shape != mask.vertices.shape:
        raise MaskFileError(f"mask file {name!r} has {len(vertices)} vertices (field 'vertices'), the Talk Mask "
                            f"has {len(mask.vertices)}; {again}")
    base = tuple(float(v) for v in _floats(raw["base"], "base", name, again))
    size = tuple(float(v) for v in _floats(raw["size"], "size", name, again))
    angle = float(_floats(raw.get("angle", 0.0), "angle", name, again))
    if not (np.isfinite(vertices).all() and all(map(math.isfinite, (*base, *size, angle)))):
        raise MaskFileError(f"mask file {name!r} has coordinates that are not finite numbers (field 'vertices', "
                            f"'base', 'size' or 'angle'); {again}")
    width, height = (int(v) for v in image_size)
    saved_width, saved_height = (int(v) for v in raw["image_size"])
    if (saved_width, saved_height) != (width, height):
        # Aspect ratios more than 2 % apart, in exact integers: a saved side may be too large for a float.
        if 50 * abs(saved_width * height - width * saved_height) > width * saved_height:
            raise MaskFileError(f"mask file {name!r} was fitted to a {_pixels(saved_width)}x{_pixels(saved_height)} "
                                f"image, not this {width}x{height} one (field 'image_size'); {again}")
        # Same picture at another resolution: the mask is stored relative to its own image.
        with np.errstate(over="ignore"):  # a coordinate near 1e308 overflows: refused just below
            vertices = vertices * [width / saved_width, height / saved_height]
        if not np.isfinite(vertices).all():
            raise MaskFileError(f"mask file {name!r} has coordinates too large to scale to this {width}x{height} "
                                f"image (field 'vertices'); {again}")
    if folded_triangles(vertices, mask.triangles, (width, height)).any():
        raise MaskFileError(f"mask file {name!r} folds triangles over each other (field 'vertices'); move the "
                            f"crossed vertices back or {again}")
    # Moving a face vertex that lies far outside the image to its edge can fold its triangles as well.
    face = mask.roles == "face"
    moved = np.where(face[:, None], np.clip(vertices, 0.0, [width - 1, height - 1]), vertices)
    if folded_triangles(moved, mask.triangles, (width, height)).any():
        raise MaskFileError(f"mask file {name!r} has face vertices outside the {width}x{height} image, and moving "
                            f"them to its edge folds triangles (field 'vertices'); move them into the image or "
                            f"{again}")
    vertices = _clamp_face(vertices, face, (width, height), f"mask file {name!r}")
    scale = (width / saved_width, height / saved_height)
    irises = _irises(raw.get("irises"), scale, name, again)
    voice = raw.get("voice", "")
    if len(voice) > 100:  # the name is checked where it is used; a page of text is no voice's name
        raise MaskFileError(f"mask file {name!r} has a field 'voice' of {len(voice)} characters, not a voice's name; "
                            "use a name 'imagetalk voices' lists")
    return FittedMask(vertices_px=vertices, triangles=mask.triangles, image_size_px=(width, height),
                      base_norm=(base[0], base[1]), size_norm=(size[0], size[1]), angle_rad=angle,
                      source="file", irises=irises, depth_px=_depth(raw.get("depth"), len(vertices), scale[1],
                                                                    name, again), voice=voice)


def _depth(raw: object, count: int, scale: float, name: str, again: str) -> np.ndarray | None:
    """The file's per-vertex depth, scaled to this image (as the generic depth scales with the face's
    height); None when it has none."""
    if raw is None:
        return None
    depth = _floats(raw, "depth", name, again)
    with np.errstate(over="ignore"):
        depth = depth * scale
    if depth.shape != (count,) or not np.isfinite(depth).all():
        raise MaskFileError(f"mask file {name!r} has a depth that is not one finite number per vertex (field "
                            f"'depth'); {again}")
    return depth


def _irises(raw: object, scale: tuple[float, float], name: str, again: str) -> tuple[Iris | None, ...]:
    """The file's irises (already checked against the schema), scaled to this image; () when it has none."""
    if raw is None:
        return ()
    found: list[Iris | None] = []
    for i, entry in enumerate(raw):  # type: ignore[arg-type]
        if entry is None:
            found.append(None)
            continue
        centre = _floats(entry["centre"], f"irises[{i}].centre", name, again)
        radius = float(_floats(entry["radius"], f"irises[{i}].radius", name, again))
        with np.errstate(over="ignore"):  # a number near 1e308 overflows: refused just below
            centre = centre * scale
            radius = radius * math.sqrt(scale[0] * scale[1])
        if not (np.isfinite(centre).all() and math.isfinite(radius)):
            raise MaskFileError(f"mask file {name!r} has an iris that is not finite numbers (field 'irises[{i}]'); "
                                f"{again}")
        found.append(Iris(centre_px=(float(centre[0]), float(centre[1])), radius_px=radius, source="file"))
    return tuple(found)
