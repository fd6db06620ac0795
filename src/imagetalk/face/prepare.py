"""Images made ready for the face models, and the rescue variants tried when a drawing gives no face.

Drawings are harder than photos for mediapipe's models: cropped tight to the
head, thin lines that alias away when shrunk, pale or oddly coloured.
:func:`find_faces <imagetalk.face.landmarks.find_faces>` tries the image as
it is, then the variants here in order, each with how to map its points back.
"""

from __future__ import annotations

from collections.abc import Iterator

import cv2
import numpy as np

from imagetalk.errors import ImageInputError
from imagetalk.types import FaceLandmarks

__all__: list[str] = []

def _to_rgb(image: np.ndarray) -> np.ndarray:
    """Any common uint8 image layout as contiguous HxWx3 RGB; alpha is put on white."""
    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise ImageInputError(f"image has dtype {img.dtype}; give 8-bit pixels (uint8)")
    if img.ndim == 2:
        return np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
    if img.ndim != 3 or img.shape[2] not in (1, 2, 3, 4):
        raise ImageInputError(f"image has shape {img.shape}; give HxW grey, HxWx3 RGB or HxWx4 RGBA")
    if img.shape[0] < 8 or img.shape[1] < 8:
        raise ImageInputError(f"image is only {img.shape[1]}x{img.shape[0]} pixels; give a larger image")
    if img.shape[2] == 1:
        return np.ascontiguousarray(np.repeat(img, 3, axis=2))
    if img.shape[2] == 2:  # grey + alpha, as PNG clip art often is
        img = np.concatenate([np.repeat(img[:, :, :1], 3, axis=2), img[:, :, 1:]], axis=2)
    if img.shape[2] == 4:
        # Transparent clip art is usually drawn for a light page; black (what
        # dropping alpha gives) would hide dark outlines.
        alpha = img[:, :, 3:4].astype(np.float32) / 255.0
        rgb = img[:, :, :3].astype(np.float32) * alpha + 255.0 * (1.0 - alpha)
        return np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def _pad_white(img: np.ndarray, frac: float) -> tuple[np.ndarray, float, np.ndarray]:
    pad = int(round(frac * max(img.shape[:2])))
    out = cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=(255, 255, 255))
    return out, 1.0, np.array([pad, pad], dtype=np.float64)


def _shrink(img: np.ndarray, max_side: int) -> tuple[np.ndarray, float, np.ndarray]:
    h, w = img.shape[:2]
    scale = max_side / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    out = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
    # Use the exact per-axis scale that was applied; round() changed it slightly.
    return out, float(np.mean([size[0] / w, size[1] / h])), np.zeros(2)


def _grey_contrast(img: np.ndarray) -> np.ndarray:
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    grey = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(grey)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)


def _variants(rgb: np.ndarray) -> Iterator[tuple[str, np.ndarray, float, np.ndarray, bool]]:
    """The image and its rescue variants, each with how to map points back.

    Yields ``(name, image, scale, offset, full_range)``; a point ``p`` in the
    variant is ``(p - offset) / scale`` in the original.
    """
    ident = (1.0, np.zeros(2))
    yield "original", rgb, *ident, False
    # A white margin: the short-range detector wants some background around a
    # face, and drawings are often cropped tight to the head.
    padded, s, off = _pad_white(rgb, 0.25)
    yield "padded", padded, s, off, False
    # A shrunk copy: thin lines in big drawings alias away in the bilinear
    # 192x192 crop; INTER_AREA keeps them as grey strokes.
    if max(rgb.shape[:2]) > 320:
        small, s2, _ = _shrink(rgb, 256)
        padded, _, off2 = _pad_white(small, 0.25)
        yield "shrunk", padded, s2, off2, False
    # Grey with local contrast: pale sketches and odd colours.
    padded, s, off = _pad_white(_grey_contrast(rgb), 0.25)
    yield "grey", padded, s, off, False
    # Small faces in a wide shot: the full-range detector.
    yield "full_range", rgb, *ident, True


def _map_back(face: FaceLandmarks, scale: float, offset: np.ndarray) -> FaceLandmarks:
    if scale == 1.0 and not offset.any():
        return face
    pts = (face.points_px - offset) / scale
    x, y, w, h = face.box_px
    box = ((x - offset[0]) / scale, (y - offset[1]) / scale, w / scale, h / scale)
    depth = None if face.depth_px is None else face.depth_px / scale
    return FaceLandmarks(points_px=pts, score=face.score, box_px=tuple(float(v) for v in box), depth_px=depth)
