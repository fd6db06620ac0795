"""From pixels back to mask coordinates: the inverse of :func:`imagetalk.face.mask.expression_to_image`.

An expression is stored as offsets in mask coordinates (paper §2.1: one unit is the face box's width or
height, along the face's own, unrolled axes). ``expression_to_image`` turns such offsets into pixels for one
fitted face: scale by the box, rotate by the face's roll, add to the neutral vertices. An editor that lets
the user drag vertices in the picture needs the way back, so that the edit is kept as offsets and fits any
other face.
"""

from __future__ import annotations

import math

import numpy as np

from imagetalk.types import FittedMask

__all__ = ["image_to_expression"]


def _rotation(angle: float) -> np.ndarray:
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def image_to_expression(fitted: FittedMask, vertices_px: np.ndarray) -> np.ndarray:
    """Offsets in mask coordinates that put the fitted mask's vertices at ``vertices_px``.

    The exact inverse of ``expression_to_image``: for any offsets ``o``,
    ``image_to_expression(fitted, expression_to_image(fitted, o))`` is ``o`` up to rounding.

    Parameters
    ----------
    fitted : FittedMask
        The mask fitted to the image.
    vertices_px : (V, 2) float array
        Vertex positions in image pixels (y down).

    Returns
    -------
    (V, 2) float array
        Offsets from the neutral face in mask coordinates; zero where a vertex is at its neutral place.

    Examples
    --------
    >>> from imagetalk.types import FittedMask
    >>> fitted = FittedMask(np.zeros((1, 2)), np.zeros((0, 3), int), (200, 100), (0.25, 0.25), (0.5, 0.5))
    >>> image_to_expression(fitted, np.array([[10.0, 5.0]])).tolist()
    [[0.1, 0.1]]
    """
    width, height = fitted.image_size_px
    size_px = np.array([fitted.size_norm[0] * width, fitted.size_norm[1] * height])
    moved = np.asarray(vertices_px, dtype=np.float64) - fitted.vertices_px
    # expression_to_image applies R (the roll) to row vectors as ``x @ R.T``; R is orthogonal, so ``@ R`` undoes it.
    return (moved @ _rotation(fitted.angle_rad)) / size_px
