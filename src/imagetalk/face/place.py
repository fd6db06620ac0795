"""Placing the Talk Mask by hand: by the face's box or by four points (the paper's global tool, §5.2).

For faces the landmark models do not find (drawings, odd crops), the CLI's
``--box`` and ``--points`` put the generic mask where the user says; the
local tools of :mod:`imagetalk.face.edit` refine it afterwards.
"""

from __future__ import annotations

import math

import numpy as np

from imagetalk.errors import SettingsError
from imagetalk.face.geometry import _fitted, _frame, _mask_to_image
from imagetalk.face.search import _check_image_size
from imagetalk.types import FittedMask, TalkMask

__all__ = ["fit_to_box", "fit_to_points", "parse_points"]

#: mediapipe landmarks of the four points ``--points`` gives: the eye centres are the
#: means of each eye's corners; 61 and 291 are the subject's right and left mouth corners.
_RIGHT_EYE = (33, 133)
_LEFT_EYE = (263, 362)
_MOUTH_RIGHT = 61
_MOUTH_LEFT = 291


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
    _check_image_size(image_size)
    x, y, w, h = box_px
    if not (w > 0 and h > 0):
        raise SettingsError(f"--box {x:g},{y:g},{w:g},{h:g} has no area; give a positive width and height")
    origin, size = np.array([x, y], dtype=float), np.array([w, h], dtype=float)
    vertices = _mask_to_image(mask.vertices, origin, size, 0.0)
    return _fitted(vertices, mask, image_size, origin, size, 0.0, "box")


def _generic_points(mask: TalkMask) -> np.ndarray:
    """The generic mask's right eye centre, left eye centre, right and left mouth corners."""
    index = {int(lm): i for i, lm in enumerate(mask.landmark_ids) if lm >= 0}
    v = mask.vertices
    return np.array([v[[index[i] for i in _RIGHT_EYE]].mean(axis=0), v[[index[i] for i in _LEFT_EYE]].mean(axis=0),
                     v[index[_MOUTH_RIGHT]], v[index[_MOUTH_LEFT]]])


def fit_to_points(mask: TalkMask, right_eye: tuple[float, float], left_eye: tuple[float, float],
                  mouth_right: tuple[float, float], mouth_left: tuple[float, float],
                  image_size: tuple[int, int]) -> FittedMask:
    """Place the generic mask by four points: eye centres and mouth corners (for ``--points``).

    The generic mask is mapped by the affine transform that sends its own eye
    centres and mouth corners onto the given points, in the least-squares
    sense. That is enough for drawings the detector rejects: the features
    land where the user clicked, the rest of the mask follows in proportion.

    Parameters
    ----------
    mask : TalkMask
        The generic mask.
    right_eye, left_eye : (x, y)
        Centres of the subject's right eye (on the image's left, as in
        mediapipe) and left eye, in image pixels.
    mouth_right, mouth_left : (x, y)
        The subject's right (image left) and left mouth corners, in pixels.
    image_size : (int, int)
        ``(width, height)`` of the image.

    Returns
    -------
    FittedMask
        ``source`` is ``"points"``.

    Raises
    ------
    SettingsError
        If the points are degenerate (on one line) or mirrored (the right eye
        to the right of the left eye), which would turn the mask inside out.
    """
    _check_image_size(image_size)
    target = np.array([right_eye, left_eye, mouth_right, mouth_left], dtype=np.float64)
    if target.shape != (4, 2) or not np.isfinite(target).all():
        raise SettingsError("--points needs four finite x,y pairs: right eye; left eye; right and left mouth "
                            "corner")
    source = _generic_points(mask)
    design = np.hstack([source, np.ones((4, 1))])
    solution, _, rank, _ = np.linalg.lstsq(design, target, rcond=None)
    linear = solution[:2].T
    det = float(np.linalg.det(linear))
    eye_px = float(np.linalg.norm(target[1] - target[0]))
    if rank < 3 or eye_px < 1.0 or abs(det) < 1e-6 * eye_px**2:
        raise SettingsError("--points are on one line; give the right eye, left eye, right mouth corner and "
                            "left mouth corner of the face")
    if det < 0:
        raise SettingsError("--points are mirrored: give the subject's right eye (on the image's left) first, "
                            "then the left eye, then the right and left mouth corners")
    vertices = np.hstack([mask.vertices, np.ones((len(mask.vertices), 1))]) @ solution
    face = mask.roles == "face"
    # The roll is the eye line's, as for a landmark fit, so expression offsets turn with the face.
    right, left = target[0], target[1]
    angle = math.atan2(left[1] - right[1], left[0] - right[0])
    origin, size = _frame(vertices[face], angle)
    return _fitted(vertices, mask, image_size, origin, size, angle, "points")


def parse_points(text: str) -> tuple[tuple[float, float], ...]:
    """Parse the CLI's ``--points "x1,y1;x2,y2;x3,y3;x4,y4"``.

    Parameters
    ----------
    text : str
        Right eye; left eye; right mouth corner; left mouth corner, in pixels.
        (Right means the subject's right, on the image's left.)

    Returns
    -------
    tuple of four (float, float)

    Raises
    ------
    SettingsError
        Naming what is wrong with the text.

    Examples
    --------
    >>> parse_points("120,140; 200,138; 130,230; 190,231")
    ((120.0, 140.0), (200.0, 138.0), (130.0, 230.0), (190.0, 231.0))
    """
    usage = ("--points wants four x,y pixel pairs separated by ';': right eye; left eye; right mouth corner; "
             "left mouth corner, e.g. \"120,140;200,138;130,230;190,231\"")
    parts = [part.strip() for part in text.strip().strip(";").split(";")]
    if len(parts) != 4:
        raise SettingsError(f"{usage}; got {len(parts)} pair(s) in {text!r}")
    points = []
    for label, part in zip(("right eye", "left eye", "right mouth corner", "left mouth corner"), parts,
                           strict=True):
        try:
            x, y = (float(value) for value in part.split(","))
        except ValueError:
            raise SettingsError(f"{usage}; the {label} {part!r} is not x,y") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise SettingsError(f"{usage}; the {label} {part!r} is not a finite number pair")
        points.append((x, y))
    return tuple(points)
