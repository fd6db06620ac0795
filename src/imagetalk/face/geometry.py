"""A Talk Mask in its image: mask coordinates to pixels and back, and folded triangles.

A fitted mask records where the mask's face box lies in the image (its base
and size in normalized image coordinates, paper Figure 2) and the face's
roll. Expression offsets are stored in mask coordinates, one unit being the
face box's width or height, so that one expression pool serves every face
(paper §2.1, §5.2); these functions turn them into pixels and back.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from imagetalk.types import FittedMask, TalkMask

__all__ = ["depth_px", "expression_to_image", "image_to_expression", "signed_areas", "folded_triangles"]

# The name the warnings have always been logged under, so logging settings that name it still apply.
log = logging.getLogger("imagetalk.face.mask")

# A triangle whose doubled signed area is below this fraction of the image's area counts as folded:
# closed lips and eyes give triangles of zero area, which rounding may turn slightly negative.
_FOLD_TOLERANCE = 1e-6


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



def folded_triangles(vertices: np.ndarray, triangles: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Which triangles are turned over (clockwise on screen) by more than rounding, or have no finite area.

    The one fold check of a fitted mask: :func:`~imagetalk.face.mask.load_fitted_mask`
    refuses a file with any, and an editor can refuse a change that adds one.

    Parameters
    ----------
    vertices : (V, 2) float array
        Vertex positions in pixels of the image, y pointing down.
    triangles : (T, 3) int array
        Vertex indices, counter-clockwise on screen when not folded.
    image_size : (int, int)
        ``(width, height)`` of the image in pixels. A triangle counts as folded
        when twice its signed area is below ``-1e-6 * width * height``
        (square pixels), so rounding in a closed mouth is not a fold.

    Returns
    -------
    (T,) bool array
        True for each folded triangle, and for each whose area is not finite
        (coordinates so large that the area overflows, or NaN).

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]])
    >>> triangles = np.array([[0, 1, 2], [0, 2, 3]])
    >>> folded_triangles(square, triangles, (20, 20)).tolist()
    [False, False]
    >>> square[1] = (12.0, 5.0)  # across the diagonal: the first triangle turns over
    >>> np.flatnonzero(folded_triangles(square, triangles, (20, 20))).tolist()
    [0]
    """
    width, height = image_size
    with np.errstate(all="ignore"):  # absurd coordinates overflow here; they count as folds
        areas = signed_areas(vertices, triangles)
    return ~np.isfinite(areas) | (areas < -_FOLD_TOLERANCE * width * height)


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



def depth_px(fitted: FittedMask, mask: TalkMask) -> np.ndarray:
    """Each vertex's depth in pixels on the fitted face: its own (``fitted.depth_px``, from its landmarks)
    where known, else the generic mask's, scaled to the face's height.

    Larger is farther; zeros for a mask made without depth (the head then turns flat).
    """
    if fitted.depth_px is not None:
        return np.asarray(fitted.depth_px, np.float64)
    if mask.depth is None:
        return np.zeros(len(fitted.vertices_px))
    return np.asarray(mask.depth, np.float64) * fitted.size_norm[1] * fitted.image_size_px[1]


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



def image_to_expression(fitted: FittedMask, vertices_px: np.ndarray) -> np.ndarray:
    """Mask-coordinate offsets that move the neutral face's vertices to ``vertices_px``.

    The exact inverse of :func:`expression_to_image`: the pixel displacement of
    each vertex from the fitted (neutral) mask is turned back by the face's
    roll and divided by the face box's size in pixels. An editor that lets the
    user move vertices in the image stores the result in an expression pool.

    Parameters
    ----------
    fitted : FittedMask
        The mask fitted to the image.
    vertices_px : (V, 2) float array
        Vertex positions in image pixels (y down), one per mask vertex.

    Returns
    -------
    (V, 2) float array
        Offsets in mask coordinates (one unit is the face box's width or
        height, along the face's own unrolled axes), such that
        ``expression_to_image(fitted, offsets)`` gives ``vertices_px`` back,
        up to rounding.

    Examples
    --------
    >>> from imagetalk.face.mask import fit_to_box, load_talk_mask
    >>> fitted = fit_to_box(load_talk_mask(), (100, 120, 200, 250), (512, 512))
    >>> moved = fitted.vertices_px + [10.0, -5.0]
    >>> np.round(image_to_expression(fitted, moved)[0], 12).tolist()  # 10 px of 200, -5 px of 250
    [0.05, -0.02]
    """
    width, height = fitted.image_size_px
    size_px = np.array([fitted.size_norm[0] * width, fitted.size_norm[1] * height])
    displacement = np.asarray(vertices_px, dtype=np.float64) - fitted.vertices_px
    # The rotation's inverse is its transpose: (d @ R.T) @ R is d again.
    return (displacement @ _rotation(fitted.angle_rad)) / size_px


def _clamp_face(vertices_px: np.ndarray, face: np.ndarray, image_size: tuple[int, int], what: str) -> np.ndarray:
    """Face vertices pulled into the image, with a warning; guard vertices may stay outside.

    A face vertex beyond the frame (a chin cut off by the picture's edge) would
    sample texture that does not exist.
    """
    width, height = image_size
    limit = np.array([width - 1, height - 1], dtype=np.float64)
    clamped = np.clip(vertices_px, 0.0, limit)
    outside = face & (clamped != vertices_px).any(axis=1)
    if not outside.any():
        return vertices_px
    log.warning("%s: %d face vertices lay outside the %dx%d image and were moved to its edge", what,
                int(outside.sum()), width, height)
    result = vertices_px.copy()
    result[outside] = clamped[outside]
    return result


def _fitted(vertices_px: np.ndarray, mask: TalkMask, image_size: tuple[int, int], origin: np.ndarray,
            size: np.ndarray, angle: float, source: str) -> FittedMask:
    width, height = image_size
    vertices_px = _clamp_face(vertices_px, mask.roles == "face", image_size, f"{source} fit")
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
