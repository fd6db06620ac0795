"""Drawing the Talk Mask over an image, to check a fit by eye."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["draw_mesh", "draw_boxes"]


def draw_mesh(image: np.ndarray, vertices_px: np.ndarray, triangles: np.ndarray,
              fixed: np.ndarray | None = None, supersample: bool = True) -> np.ndarray:
    """The image with the mesh's edges and vertices drawn on it.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB picture.
    vertices_px : (V, 2) float array
        Vertex positions in pixels.
    triangles : (T, 3) int array
        The mesh.
    fixed : (V,) bool array, optional
        Vertices that never move (the guard ring), drawn in another colour.
    supersample : bool, optional
        Draw an image under 1200 px at twice its size, for thinner, smoother lines (the result is then
        twice the size). False draws at the image's own size, about four times faster: for live display.

    Returns
    -------
    (H, W, 3) or (2H, 2W, 3) uint8 array
        A new RGB image; the input is unchanged.
    """
    height, width = image.shape[:2]
    # Draw at twice the size for thin, smooth lines on small images.
    scale = 2 if supersample and max(width, height) < 1200 else 1
    canvas = (cv2.resize(image, (width * scale, height * scale), interpolation=cv2.INTER_LINEAR) if scale > 1
              else np.array(image, dtype=np.uint8, copy=True))
    points = np.round(vertices_px * scale * 16).astype(np.int32)  # 4 bits of sub-pixel precision
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    edges = np.unique(np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1), axis=0)
    # All edges in one call (a call per edge, and finding the edges in Python, took 9 of 12 ms at 512 px).
    cv2.polylines(canvas, list(points[edges]), False, (60, 220, 90), 1, cv2.LINE_AA, shift=4)
    for index, point in enumerate(points):
        colour = (250, 170, 40) if fixed is not None and fixed[index] else (240, 40, 60)
        cv2.circle(canvas, tuple(point), scale * 16, colour, -1, cv2.LINE_AA, shift=4)
    return canvas


def draw_boxes(image: np.ndarray, boxes_px: list[tuple[float, float, float, float]]) -> np.ndarray:
    """The image with each box drawn and numbered (0, 1, ... in the order given), to tell faces apart.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB picture.
    boxes_px : list of (x, y, w, h)
        Boxes in pixels.

    Returns
    -------
    (H, W, 3) uint8 array
        A new RGB image; the input is unchanged.
    """
    canvas = np.array(image, dtype=np.uint8, copy=True)
    # Lines and numbers in proportion to the picture, so they read on a 10,000 px photo as on a 512 px one.
    thick = max(2, round(max(image.shape[:2]) / 400))
    for number, (x, y, w, h) in enumerate(boxes_px):
        top_left, bottom_right = (round(x), round(y)), (round(x + w), round(y + h))
        cv2.rectangle(canvas, top_left, bottom_right, (255, 230, 0), thick, cv2.LINE_AA)
        size = max(0.6, min(w, h) / 60)
        origin = (round(x) + thick, max(round(y) - 2 * thick, round(22 * size)))
        for colour, width in (((0, 0, 0), 3 * thick), ((255, 230, 0), thick)):
            cv2.putText(canvas, str(number), origin, cv2.FONT_HERSHEY_SIMPLEX, size, colour, width, cv2.LINE_AA)
    return canvas
