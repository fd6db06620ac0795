"""The steady crop a video or the page shows of a picture, and the size of its frames.

Computed once from the neutral mask, never from a pose, so the crop does not follow the head. Part of the
composition layer: :mod:`imagetalk.view` re-exports every name, and the CLI, the live window and the web
page reach them through it or :mod:`imagetalk.pipeline`.
"""

from __future__ import annotations

import dataclasses

from imagetalk.errors import TimelineFileError
from imagetalk.face.mask import load_talk_mask
from imagetalk.settings import FRAMINGS
from imagetalk.types import Face, Timeline

__all__ = ["FRAMINGS", "BUST_BELOW", "frame_box", "default_framing", "framed", "framing_of", "output_size"]

#: The long side of the frames when no size is given and the crop is larger.
_MAX_DEFAULT_SIDE = 1920
#: Each crop in face heights (the fitted face oval's box): (height, width / height, top above the oval's top).
#: ``face`` is a square 1.8 face heights tall whose centre lies 0.6 face heights below the oval's top (about
#: the nose), so it shows the head with 0.3 above and 0.5 of neck below; ``bust`` is 4:5, 3.2 face heights
#: tall, starting 0.35 above the head, so the face sits in its upper third and the shoulders show.
_CROPS = {"face": (1.8, 1.0, 0.3), "bust": (3.2, 0.8, 0.35)}
#: With a face box smaller than this share of the image's height, the video is framed as a bust by default.
#: The box runs from the brows to the chin, so a head-and-shoulders picture (the astronaut: 0.21) is framed
#: already and stays whole; a half-length portrait (about 0.12) or a full-length one (0.05) is cropped.
BUST_BELOW = 1 / 6


def _face_box(face: Face) -> tuple[float, float, float, float]:
    """``(left, top, right, bottom)`` of the fitted face oval in image pixels (the neutral face)."""
    oval = face.mask.vertices_px[list(load_talk_mask().groups["face_oval"])]
    (left, top), (right, bottom) = oval.min(axis=0), oval.max(axis=0)
    return float(left), float(top), float(right), float(bottom)


def default_framing(face: Face) -> str:
    """``"bust"`` when the face box is under :data:`BUST_BELOW` (a sixth) of the image's height (a full-length
    or half-length portrait), else ``"full"`` (a head shot is framed already)."""
    _left, top, _right, bottom = _face_box(face)
    return "bust" if bottom - top < BUST_BELOW * face.image.shape[0] else "full"


def frame_box(face: Face, framing: str | None = None) -> tuple[int, int, int, int]:
    """The steady crop of ``framing`` (:data:`FRAMINGS`; :func:`default_framing` if ``None``) in image pixels.

    Computed once from the neutral mask, never from a pose, so the crop does not follow the head.
    Returns the half-open ``(x0, y0, x1, y1)``: moved inside the image, cut to it where it is larger
    (the aspect then gives way), with even width and height.
    """
    framing = framing or default_framing(face)
    height, width = face.image.shape[:2]
    if framing == "full":
        return 0, 0, width, height
    tall, aspect, above = _CROPS[framing]
    left, top, right, bottom = _face_box(face)
    face_h = bottom - top
    crop_w, crop_h = min(width, tall * aspect * face_h), min(height, tall * face_h)
    x0 = min(max((left + right - crop_w) / 2, 0.0), width - crop_w)
    y0 = min(max(top - above * face_h, 0.0), height - crop_h)
    x0, y0 = round(x0), round(y0)
    crop_w = max(2, min(round(crop_w), width - x0) // 2 * 2)
    crop_h = max(2, min(round(crop_h), height - y0) // 2 * 2)
    return x0, y0, x0 + crop_w, y0 + crop_h


def framing_of(face: Face, crop_px: tuple[int, int, int, int]) -> str:
    """The name of the framing whose crop is ``crop_px`` (``"crop"`` for one made by hand).

    A crop that is the whole image is ``"full"``, even where a tighter framing, cut to a small image, is the
    whole image too.
    """
    names = sorted(FRAMINGS, key=lambda name: name != "full")
    return next((name for name in names if frame_box(face, name) == tuple(crop_px)), "crop")


def framed(face: Face, timeline: Timeline, framing: str | None) -> Timeline:
    """``timeline`` with its crop: that of ``framing`` if given, else its own, else the default rule's.

    Raises
    ------
    TimelineFileError
        If the timeline's own crop does not lie inside this face's image (it was made for another picture).
    """
    if framing is not None or timeline.crop_px is None:
        return dataclasses.replace(timeline, crop_px=frame_box(face, framing))
    x0, y0, x1, y1 = timeline.crop_px
    height, width = face.image.shape[:2]
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise TimelineFileError(f"the timeline's crop {x0},{y0},{x1},{y1} does not lie inside this {width}x{height} "
                                "image; give --frame face, bust or full to frame it anew")
    return timeline


def output_size(face: Face, size: int | None = None, crop_px: tuple[int, int, int, int] | None = None
                ) -> tuple[int, int]:
    """``(width, height)`` of the frames of ``crop_px`` (the whole image if ``None``): the long side ``size``
    (the crop's own, at most 1920, if ``None``), even."""
    height, width = face.image.shape[:2]
    if crop_px is not None:
        width, height = crop_px[2] - crop_px[0], crop_px[3] - crop_px[1]
    long_side = max(width, height)
    target = size or min(long_side, _MAX_DEFAULT_SIDE)
    scale = target / long_side if target != long_side else 1.0
    return max(2, round(width * scale / 2) * 2), max(2, round(height * scale / 2) * 2)
