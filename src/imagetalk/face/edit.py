"""The paper's manual adjustment tools for a fitted Talk Mask (§5.2, Figure 7).

* Global: move and resize the mask's bounding box; the whole mask follows
  (:func:`move_box`).
* Local, drag-with-force (:func:`drag_with_force`): dragging one vertex T
  moves every other vertex inside the box so that its ratio to the box side
  is kept. Seen from the box corner of its quadrant (O upper left, P upper
  right, R lower left, Q lower right), a vertex A keeps ``OA : OT`` while T
  moves, separately along x and y. The map is piecewise linear along each
  axis and fixes the box's edges, so the box's outline, and everything
  beyond it, never moves.
* Local, one vertex only (:func:`move_vertex`).

The array functions are pure: they return new arrays and never write to
their inputs. Guard vertices (the fixed ring round the head) are never moved
by the local tools of :func:`drag_fitted`, so the background stays put.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from imagetalk.types import FittedMask, Iris, TalkMask

__all__ = ["drag_with_force", "move_vertex", "move_box", "drag_fitted", "fitted_box", "place_iris"]

#: The mask's eye groups in the order of ``FittedMask.irises``.
_EYES = ("right_eye", "left_eye")

Box = tuple[float, float, float, float]


def _axis_scale(values: np.ndarray, low: float, high: float, old: float, new: float) -> np.ndarray:
    """One axis of drag-with-force: keep each value's ratio to the corner on its side of ``old``.

    Values below ``old`` are measured from ``low`` (the box's left or top side),
    the others from ``high``; ``old`` goes to ``new``; ``low`` and ``high`` stay.
    """
    out = values.astype(np.float64, copy=True)
    below = values < old
    # A dragged vertex lying on a side has no extent to scale on that side: leave those alone.
    if old - low > 1e-12:
        out[below] = low + (values[below] - low) * ((new - low) / (old - low))
    if high - old > 1e-12:
        # A T on the low side itself must not drag that side along: only what lies beyond it scales.
        above = values > old if old - low <= 1e-12 else ~below
        out[above] = high + (values[above] - high) * ((new - high) / (old - high))
    return out


def drag_with_force(vertices: np.ndarray, box: Box, index: int, new_position: tuple[float, float] | np.ndarray,
                    movable: np.ndarray | None = None) -> np.ndarray:
    """Drag vertex ``index`` to ``new_position`` with the paper's drag-with-force (Figure 7).

    For a vertex A at the upper left of the dragged vertex T, the ratio of OA
    to OT is kept, O being the box's upper-left corner; lower left uses R (the
    lower-left corner), upper right P and lower right Q. The ratio is kept
    per axis, so a vertex on a side of the box stays on it and the four
    corners never move.

    Parameters
    ----------
    vertices : (V, 2) float array
        Vertex positions (pixels or mask coordinates, y down).
    box : (x, y, w, h)
        The bounding box, in the same coordinates.
    index : int
        The dragged vertex T.
    new_position : (float, float)
        Where T is dropped; clipped into the box, because beyond a side the
        ratios would turn negative and fold the mesh.
    movable : (V,) bool array, optional
        Vertices allowed to move (e.g. ``roles == "face"``); the others stay.
        Vertices outside the box never move either.

    Returns
    -------
    (V, 2) float array
        New positions; T is exactly at (the clipped) ``new_position``.

    Examples
    --------
    >>> v = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    >>> drag_with_force(v, (0, 0, 4, 4), 1, (3.0, 2.0)).tolist()
    [[1.5, 1.0], [3.0, 2.0], [3.5, 3.0]]
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    x, y, w, h = (float(v) for v in box)
    if not (w > 0 and h > 0):
        raise ValueError(f"box {box!r} has no area")
    target = np.clip(np.asarray(new_position, dtype=np.float64), [x, y], [x + w, y + h])
    old = vertices[index]
    moved = vertices.copy()
    moved[:, 0] = _axis_scale(vertices[:, 0], x, x + w, float(old[0]), float(target[0]))
    moved[:, 1] = _axis_scale(vertices[:, 1], y, y + h, float(old[1]), float(target[1]))
    # A little slack: the face box is the face vertices' own bounding box, computed in floats.
    slack = 1e-9 * (w + h)
    inside = ((vertices >= [x - slack, y - slack]) & (vertices <= [x + w + slack, y + h + slack])).all(axis=1)
    keep = ~inside if movable is None else ~(inside & np.asarray(movable, dtype=bool))
    moved[keep] = vertices[keep]
    moved[index] = target  # exactly where dropped, even if T itself was outside the box
    return moved


def move_vertex(vertices: np.ndarray, index: int, new_position: tuple[float, float] | np.ndarray) -> np.ndarray:
    """Move one vertex only (the editor's plain mode); every other vertex stays.

    Parameters
    ----------
    vertices : (V, 2) float array
    index : int
    new_position : (float, float)

    Returns
    -------
    (V, 2) float array
        A new array.
    """
    moved = np.array(vertices, dtype=np.float64, copy=True)
    moved[index] = np.asarray(new_position, dtype=np.float64)
    return moved


def _rotation(angle: float) -> np.ndarray:
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def fitted_box(fitted: FittedMask) -> Box:
    """The fitted mask's face box ``(x, y, w, h)`` in pixels, in the face's unrolled axes.

    ``(x, y)`` is the box's upper left turned back by the face's roll, so for
    an upright face (``angle_rad == 0``) it is the plain image box.
    """
    width, height = fitted.image_size_px
    base = np.array([fitted.base_norm[0] * width, fitted.base_norm[1] * height])
    origin = _rotation(-fitted.angle_rad) @ base
    return (float(origin[0]), float(origin[1]), fitted.size_norm[0] * width, fitted.size_norm[1] * height)


def move_box(fitted: FittedMask, new_box: Box) -> FittedMask:
    """Move and resize the mask's bounding box; every vertex follows (the paper's global tool).

    Each vertex keeps its position relative to the box, so local edits made
    before survive. The guard ring follows too: it is placed relative to the
    box, and leaving it behind would tear the mesh.

    Parameters
    ----------
    fitted : FittedMask
    new_box : (x, y, w, h)
        The new box in pixels. For a rolled face, in the face's unrolled axes
        (as :func:`fitted_box` returns); for an upright face, the image box.

    Returns
    -------
    FittedMask
        With the new base and size; ``source`` ends in ``"+box"``.
    """
    x, y, w, h = (float(v) for v in new_box)
    if not (w > 0 and h > 0):
        raise ValueError(f"box {new_box!r} has no area")
    ox, oy, ow, oh = fitted_box(fitted)
    back, forth = _rotation(-fitted.angle_rad), _rotation(fitted.angle_rad)
    local = (fitted.vertices_px @ back.T - [ox, oy]) / [ow, oh]
    vertices = (np.array([x, y]) + local * [w, h]) @ forth.T
    width, height = fitted.image_size_px
    base = forth @ np.array([x, y])
    source = fitted.source if fitted.source.endswith("+box") else f"{fitted.source}+box"
    # The face's own depth grows with the face, as the generic one does with its height.
    depth = None if fitted.depth_px is None else fitted.depth_px * (h / oh)
    return replace(fitted, vertices_px=vertices, base_norm=(float(base[0] / width), float(base[1] / height)),
                   size_norm=(w / width, h / height), source=source,
                   irises=_irises_with_eyes(fitted.irises, fitted.vertices_px, vertices), depth_px=depth)


def drag_fitted(fitted: FittedMask, mask: TalkMask, index: int, new_position_px: tuple[float, float],
                force: bool = True) -> FittedMask:
    """Drag one vertex of a fitted mask, in image pixels; guard vertices stay fixed.

    Parameters
    ----------
    fitted : FittedMask
    mask : TalkMask
        The generic mask, for the vertex roles.
    index : int
        The vertex to drag; must be a face vertex.
    new_position_px : (float, float)
        Where it is dropped, in image pixels.
    force : bool
        Drag-with-force (True) or move this vertex only (False).

    Returns
    -------
    FittedMask
        The same box, base and size; only the vertices differ.
    """
    if mask.roles[index] != "face":
        raise ValueError(f"vertex {index} is a {mask.roles[index]} vertex; only face vertices can be dragged")
    if not force:
        vertices = move_vertex(fitted.vertices_px, index, new_position_px)
        irises = _irises_with_eyes(fitted.irises, fitted.vertices_px, vertices)
        return replace(fitted, vertices_px=vertices, irises=irises)
    # Work in the face's own axes, where the box is axis-aligned as in Figure 7.
    back, forth = _rotation(-fitted.angle_rad), _rotation(fitted.angle_rad)
    local = fitted.vertices_px @ back.T
    target = back @ np.asarray(new_position_px, dtype=np.float64)
    moved = drag_with_force(local, fitted_box(fitted), index, target, movable=mask.roles == "face")
    # Rotating back and forth would change the still vertices by rounding: copy those exactly.
    result = fitted.vertices_px.copy()
    changed = (moved != local).any(axis=1)
    result[changed] = moved[changed] @ forth.T
    return replace(fitted, vertices_px=result, irises=_irises_with_eyes(fitted.irises, fitted.vertices_px, result))


def place_iris(fitted: FittedMask, eye: int, centre_px: tuple[float, float], radius_px: float) -> FittedMask:
    """The mask with the iris of eye ``eye`` (0: ``right_eye``, 1: ``left_eye``) set by hand (``source="file"``).

    Raises
    ------
    ValueError
        For an eye other than 0 or 1, or a radius that is not positive and finite.
    """
    if eye not in (0, 1):
        raise ValueError(f"eye {eye!r} is not 0 (right_eye) or 1 (left_eye)")
    if not (math.isfinite(radius_px) and radius_px > 0) or not all(math.isfinite(v) for v in centre_px):
        raise ValueError(f"iris {centre_px!r}, {radius_px!r} needs a finite centre and a positive radius")
    irises = list(fitted.irises) + [None] * (2 - len(fitted.irises))
    irises[eye] = Iris((float(centre_px[0]), float(centre_px[1])), float(radius_px), source="file")
    return replace(fitted, irises=tuple(irises))


def _irises_with_eyes(irises: tuple, before: np.ndarray, after: np.ndarray) -> tuple:
    """Each iris moved with its eye's corners from ``before`` to ``after`` (the similarity of the two corners,
    its scale on the radius): an edit of the mask keeps the irises in their eyes."""
    if not irises:
        return irises
    from imagetalk.face.generic import load_talk_mask

    groups = load_talk_mask().groups
    moved = []
    for name, iris in zip(_EYES, irises, strict=False):
        if iris is None:
            moved.append(None)
            continue
        upper = groups[f"{name}_upper"]
        a0, a1, b0, b1 = before[upper[0]], before[upper[-1]], after[upper[0]], after[upper[-1]]
        if np.array_equal(a0, b0) and np.array_equal(a1, b1):
            moved.append(iris)
            continue
        va, vb = a1 - a0, b1 - b0
        na = float(va @ va)
        if na < 1e-12:
            moved.append(iris)
            continue
        cs, sn = float(va @ vb) / na, float(va[0] * vb[1] - va[1] * vb[0]) / na
        p = np.asarray(iris.centre_px, np.float64) - a0
        centre = b0 + np.array([cs * p[0] - sn * p[1], sn * p[0] + cs * p[1]])
        moved.append(replace(iris, centre_px=(float(centre[0]), float(centre[1])),
                             radius_px=float(iris.radius_px * math.hypot(cs, sn))))
    return tuple(moved) + tuple(irises[len(moved):])
