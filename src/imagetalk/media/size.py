"""The size a picture file stores, read from its header, to report pixels of the image as the user gave it.

:func:`load_image <imagetalk.media.image.load_image>` shrinks pictures longer than its limit; the
face list (``imagetalk faces``) still gives boxes in the file's own pixels.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["stored_size", "source_scale"]


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    position = 2
    while position + 9 < len(data) and data[position] == 0xFF:
        marker = data[position + 1]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return (int.from_bytes(data[position + 7:position + 9], "big"),
                    int.from_bytes(data[position + 5:position + 7], "big"))
        position += 2 + int.from_bytes(data[position + 2:position + 4], "big")
    return None


def stored_size(path: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(width, height)`` a PNG or JPEG file stores, before any EXIF rotation; ``None`` for other files.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    (int, int) or None
    """
    try:
        with open(Path(path), "rb") as file:
            head = file.read(256 * 1024)  # a JPEG's frame header follows its EXIF block, usually within 64 KB
    except OSError:
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) >= 24:
        return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if head[:2] == b"\xff\xd8":
        return _jpeg_size(head)
    return None


def source_scale(path: str | os.PathLike[str], image: np.ndarray) -> tuple[float, float]:
    """How many of the file's pixels (after EXIF orientation) one pixel of the loaded ``image`` is, per axis.

    Parameters
    ----------
    path : path-like
        The picture's file.
    image : (H, W, 3) array
        The picture as loaded from it (perhaps shrunk).

    Returns
    -------
    (float, float)
        ``(1.0, 1.0)`` when the file's size cannot be read from its header.
    """
    size = stored_size(path)
    height, width = image.shape[:2]
    if size is None or min(size) <= 0:
        return 1.0, 1.0
    # EXIF orientations 5-8 turn the picture a quarter: the loaded aspect tells whether it was turned.
    if (size[0] > size[1]) != (width > height) and size[0] != size[1]:
        size = (size[1], size[0])
    return size[0] / width, size[1] / height
