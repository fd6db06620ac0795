"""Drawing the Talk Mask over an image, to check a fit by eye."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["draw_mesh"]


def draw_mesh(image: np.ndarray, vertices_px: np.ndarray, triangles: np.ndarray,
              fixed: np.ndarray | None = None) -> np.ndarray:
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

    Returns
    -------
    (H, W, 3) uint8 array
        A new RGB image; the input is unchanged.
    """
    height, width = image.shape[:2]
    # Draw at twice the size for thin, smooth lines on small images.
    scale = 2 if max(width, height) < 1200 else 1
    canvas = cv2.resize(image, (width * scale, height * scale), interpolation=cv2.INTER_LINEAR)
    points = np.round(vertices_px * scale * 16).astype(np.int32)  # 4 bits of sub-pixel precision
    edges = {tuple(sorted((int(a), int(b)))) for tri in triangles for a, b in zip(tri, np.roll(tri, -1), strict=True)}
    for a, b in edges:
        cv2.line(canvas, tuple(points[a]), tuple(points[b]), (60, 220, 90), 1, cv2.LINE_AA, shift=4)
    for index, point in enumerate(points):
        colour = (250, 170, 40) if fixed is not None and fixed[index] else (240, 40, 60)
        cv2.circle(canvas, tuple(point), 2 * 16, colour, -1, cv2.LINE_AA, shift=4)
    return canvas
