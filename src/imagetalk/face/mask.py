"""The generic Talk Mask, its expression pool, and fitting it to one image.

The mask lives in its own coordinate system: the bounding box of its face
vertices spans [0, 1] x [0, 1]. A fitted mask records where that box lies in
the image (its base and size in normalized image coordinates, paper Figure 2)
and the face's roll, so that expression offsets stored in mask coordinates
can be turned into pixels for any face (paper §2.1, §5.2).
"""

from __future__ import annotations

import json
import math
import os
from importlib import resources
from pathlib import Path

import numpy as np

from imagetalk.errors import MaskFileError
from imagetalk.files import atomic_path
from imagetalk.types import ExpressionPool, FaceLandmarks, FittedMask, TalkMask

__all__ = [
    "load_talk_mask",
    "load_expressions",
    "fit_to_landmarks",
    "fit_to_box",
    "expression_to_image",
    "save_fitted_mask",
    "load_fitted_mask",
    "signed_areas",
]

_MASK_FORMAT = "imagetalk.talk_mask"
_POOL_FORMAT = "imagetalk.expressions"
_FITTED_FORMAT = "imagetalk.fitted_mask"
_FITTED_VERSION = 1

# Upper and lower inner-lip landmarks that face each other, left to right;
# a closed mouth may put them in the wrong order by a fraction of a pixel.
_INNER_LIP_PAIRS = ((191, 95), (80, 88), (81, 178), (82, 87), (13, 14), (312, 317), (311, 402),
                    (310, 318), (415, 324))
#: A mouth whose inner lips are less than this fraction of its width apart counts as closed.
_CLOSED_MOUTH_GAP = 0.12
_EYELID_PAIRS = ((246, 7), (161, 144), (159, 145), (157, 153), (173, 155),
                 (466, 249), (388, 373), (386, 374), (384, 380), (398, 382))


def _data_text(name: str) -> str:
    return resources.files("imagetalk").joinpath("data", name).read_text(encoding="utf-8")


def load_talk_mask() -> TalkMask:
    """The generic Talk Mask shipped with the package.

    Returns
    -------
    TalkMask
        Vertices in mask coordinates, fixed triangles and named vertex groups.

    Examples
    --------
    >>> mask = load_talk_mask()
    >>> len(mask.vertices) < 200 and len(mask.triangles) < 350
    True
    """
    raw = json.loads(_data_text("talk_mask.json"))
    if raw.get("format") != _MASK_FORMAT:
        raise MaskFileError("the packaged Talk Mask is damaged; reinstall imagetalk")
    return TalkMask(
        vertices=np.asarray(raw["vertices"], dtype=np.float64),
        triangles=np.asarray(raw["triangles"], dtype=np.int32),
        landmark_ids=np.asarray(raw["landmark_ids"], dtype=np.int32),
        roles=np.asarray(raw["roles"]),
        groups={name: tuple(ids) for name, ids in raw["groups"].items()},
    )


def load_expressions() -> ExpressionPool:
    """The expression pool shipped with the package (paper §2.1).

    Returns
    -------
    ExpressionPool
        Per-vertex offsets in mask coordinates for each mouth shape and the blink.
    """
    raw = json.loads(_data_text("expressions.json"))
    if raw.get("format") != _POOL_FORMAT:
        raise MaskFileError("the packaged expression pool is damaged; reinstall imagetalk")
    return ExpressionPool({name: np.asarray(v, dtype=np.float64) for name, v in raw["expressions"].items()})


def signed_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Twice the signed area of each triangle; positive means counter-clockwise on screen.

    Parameters
    ----------
    vertices : (V, 2) float array
        Positions with y pointing down.
    triangles : (T, 3) int array

    Returns
    -------
    (T,) float array
    """
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    # With y down, a counter-clockwise triangle on screen has a negative cross product.
    return -((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _rotation(angle: float) -> np.ndarray:
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def _frame(face_px: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Origin and size of the face box in the face's own (unrolled) axes."""
    unrolled = face_px @ _rotation(-angle).T
    low = unrolled.min(axis=0)
    return low, unrolled.max(axis=0) - low


def _mask_to_image(mask_xy: np.ndarray, origin: np.ndarray, size: np.ndarray, angle: float) -> np.ndarray:
    return (origin + mask_xy * size) @ _rotation(angle).T


def _fitted(vertices_px: np.ndarray, mask: TalkMask, image_size: tuple[int, int], origin: np.ndarray,
            size: np.ndarray, angle: float, source: str) -> FittedMask:
    width, height = image_size
    base_px = origin @ _rotation(angle).T
    return FittedMask(
        vertices_px=vertices_px,
        triangles=mask.triangles,
        image_size_px=(int(width), int(height)),
        base_norm=(float(base_px[0] / width), float(base_px[1] / height)),
        size_norm=(float(size[0] / width), float(size[1] / height)),
        angle_rad=float(angle),
        source=source,
    )


def _untangle_pairs(points: np.ndarray, mask: TalkMask, angle: float) -> None:
    """Put lower lips and lids below their upper partners, in place (in the face's axes)."""
    index = {int(lm): i for i, lm in enumerate(mask.landmark_ids) if lm >= 0}
    rot_back = _rotation(-angle)
    for upper_lm, lower_lm in _INNER_LIP_PAIRS + _EYELID_PAIRS:
        if upper_lm not in index or lower_lm not in index:
            continue
        upper, lower = index[upper_lm], index[lower_lm]
        up, low = rot_back @ points[upper], rot_back @ points[lower]
        if low[1] < up[1]:
            middle_y = (low[1] + up[1]) / 2
            up[1] = low[1] = middle_y
            points[upper] = _rotation(angle) @ up
            points[lower] = _rotation(angle) @ low


def _close_slightly_open_lips(points: np.ndarray, mask: TalkMask, angle: float) -> None:
    """Treat a mouth that is open by a sliver as closed, in place.

    Landmark models often leave a small gap between the inner lips of a closed
    mouth. Closing it in the mask gives that strip of lip to the lip triangles,
    so the lips keep their colour when they part and the mouth interior is
    drawn only where the mouth really opens.
    """
    index = {int(lm): i for i, lm in enumerate(mask.landmark_ids) if lm >= 0}
    if not all(lm in index for pair in _INNER_LIP_PAIRS for lm in pair) or 61 not in index or 291 not in index:
        return
    rot_back = _rotation(-angle)
    width = abs((rot_back @ (points[index[291]] - points[index[61]]))[0])
    gaps = [(rot_back @ (points[index[low]] - points[index[up]]))[1] for up, low in _INNER_LIP_PAIRS]
    if max(gaps) < _CLOSED_MOUTH_GAP * width:
        for upper_lm, lower_lm in _INNER_LIP_PAIRS:
            upper, lower = index[upper_lm], index[lower_lm]
            points[upper] = points[lower] = (points[upper] + points[lower]) / 2


def fit_to_landmarks(mask: TalkMask, landmarks: FaceLandmarks, image_size: tuple[int, int]) -> FittedMask:
    """Fit the Talk Mask to a face from its landmarks (automatic fitting).

    Every face vertex follows its landmark. The guard ring, which keeps the
    background still, is placed from the generic mask through the face's box
    and roll, and pushed outward wherever it would fold a triangle.

    Parameters
    ----------
    mask : TalkMask
        The generic mask.
    landmarks : FaceLandmarks
        468 face landmarks in image pixels.
    image_size : (int, int)
        ``(width, height)`` of the image.

    Returns
    -------
    FittedMask
    """
    points = landmarks.points_px
    face = mask.landmark_ids >= 0
    vertices = np.empty_like(mask.vertices)
    vertices[face] = points[mask.landmark_ids[face]]
    right_eye = points[[33, 133]].mean(axis=0)
    left_eye = points[[263, 362]].mean(axis=0)
    angle = math.atan2(left_eye[1] - right_eye[1], left_eye[0] - right_eye[0])
    _untangle_pairs(vertices, mask, angle)
    _close_slightly_open_lips(vertices, mask, angle)
    origin, size = _frame(vertices[face], angle)
    placed = ~face
    centre = vertices[face].mean(axis=0)
    guard = _mask_to_image(mask.vertices[placed], origin, size, angle)
    touches_guard = placed[mask.triangles].any(axis=1)
    for _ in range(8):
        vertices[placed] = guard
        if (signed_areas(vertices, mask.triangles[touches_guard]) > 0).all():
            break
        # A face far from the generic shape can cross the ring: widen it.
        guard = centre + (guard - centre) * 1.12
    return _fitted(vertices, mask, image_size, origin, size, angle, "landmarks")


def fit_to_box(mask: TalkMask, box_px: tuple[float, float, float, float],
               image_size: tuple[int, int]) -> FittedMask:
    """Place the generic mask so its face box fills ``box_px`` (the paper's global tool, §5.2).

    Parameters
    ----------
    mask : TalkMask
        The generic mask.
    box_px : (x, y, w, h)
        Where the face box goes, in image pixels.
    image_size : (int, int)
        ``(width, height)`` of the image.

    Returns
    -------
    FittedMask
    """
    x, y, w, h = box_px
    origin, size = np.array([x, y], dtype=float), np.array([w, h], dtype=float)
    vertices = _mask_to_image(mask.vertices, origin, size, 0.0)
    return _fitted(vertices, mask, image_size, origin, size, 0.0, "box")


def expression_to_image(fitted: FittedMask, offsets: np.ndarray) -> np.ndarray:
    """Vertex positions in pixels of the neutral face plus mask-coordinate offsets.

    Parameters
    ----------
    fitted : FittedMask
        The mask fitted to the image.
    offsets : (V, 2) float array
        Offsets in mask coordinates (one unit is the face box's width or height).

    Returns
    -------
    (V, 2) float array
        ``FacialExpression = GenericTalkMask + ExpressionMask``, in image pixels.
    """
    width, height = fitted.image_size_px
    size_px = np.array([fitted.size_norm[0] * width, fitted.size_norm[1] * height])
    return fitted.vertices_px + (offsets * size_px) @ _rotation(fitted.angle_rad).T


def save_fitted_mask(fitted: FittedMask, path: str | os.PathLike[str]) -> None:
    """Write a fitted mask as JSON, atomically (a temporary file, then a rename).

    Vertices are stored in normalized image coordinates, so the mask also fits
    the same image at another resolution.
    """
    width, height = fitted.image_size_px
    payload = {
        "format": _FITTED_FORMAT,
        "version": _FITTED_VERSION,
        "image_size": [width, height],
        "base": list(fitted.base_norm),
        "size": list(fitted.size_norm),
        "angle": fitted.angle_rad,
        "source": fitted.source,
        "vertices": np.round(fitted.vertices_px / [width, height], 6).tolist(),
    }
    with atomic_path(path) as temp:
        temp.write_text(json.dumps(payload, indent=1), encoding="utf-8")


def load_fitted_mask(path: str | os.PathLike[str], mask: TalkMask, image_size: tuple[int, int]) -> FittedMask:
    """Read a mask written by :func:`save_fitted_mask` and place it on an image of ``image_size``.

    Raises
    ------
    MaskFileError
        If the file is missing, not JSON, of another format or version, or its
        vertices are missing, not finite, or do not match the Talk Mask.
    """
    name = str(path)
    try:
        raw = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MaskFileError(f"mask file {name!r} does not exist; make one with 'imagetalk fit IMAGE -o "
                            "MASK.json'") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise MaskFileError(f"mask file {name!r} is not valid JSON ({error}); fit the face again with "
                            "'imagetalk fit'") from None
    if not isinstance(raw, dict) or raw.get("format") != _FITTED_FORMAT:
        raise MaskFileError(f"{name!r} is not an Image Talk mask file; make one with 'imagetalk fit'")
    if raw.get("version") != _FITTED_VERSION:
        raise MaskFileError(f"mask file {name!r} has version {raw.get('version')!r}, this Image Talk reads "
                            f"version {_FITTED_VERSION}; fit the face again with 'imagetalk fit'")
    try:
        vertices = np.asarray(raw["vertices"], dtype=np.float64)
        base = tuple(float(v) for v in raw["base"])
        size = tuple(float(v) for v in raw["size"])
        angle = float(raw.get("angle", 0.0))
    except (KeyError, TypeError, ValueError) as error:
        raise MaskFileError(f"mask file {name!r} lacks or mangles a field ({error}); fit the face again "
                            "with 'imagetalk fit'") from None
    if vertices.shape != mask.vertices.shape:
        raise MaskFileError(f"mask file {name!r} has {vertices.shape[0] if vertices.ndim else 0} vertices, "
                            f"the Talk Mask has {len(mask.vertices)}; fit the face again with 'imagetalk fit'")
    if not (np.isfinite(vertices).all() and all(map(math.isfinite, (*base, *size, angle)))):
        raise MaskFileError(f"mask file {name!r} has coordinates that are not finite numbers; fit the face "
                            "again with 'imagetalk fit'")
    if len(base) != 2 or len(size) != 2 or min(size) <= 0:
        raise MaskFileError(f"mask file {name!r} has a bad base or size; fit the face again with "
                            "'imagetalk fit'")
    width, height = image_size
    vertices_px = vertices * [width, height]
    if (signed_areas(vertices_px, mask.triangles) < -1e-6).any():
        raise MaskFileError(f"mask file {name!r} folds triangles over each other; move the crossed vertices "
                            "back or fit the face again with 'imagetalk fit'")
    return FittedMask(vertices_px=vertices_px, triangles=mask.triangles, image_size_px=(width, height),
                      base_norm=(base[0], base[1]), size_norm=(size[0], size[1]), angle_rad=angle,
                      source="file")
