"""Every face in a picture, small faces in big photos and group photos included, in one documented order.

The whole-image pass (:func:`find_faces <imagetalk.face.landmarks.find_faces>` on a copy at most
:data:`DETECT_MAX_SIDE` pixels long) sees the picture at the detector's 128 or 192 pixels, so a
100 px face in a 7,000 px photo is a few pixels wide there and is missed. When that pass finds no
face, or only faces small beside the picture, a second pass searches a pyramid of overlapping
192 px tiles with the full-range detector:

* the picture is shrunk (``INTER_AREA``) so that the smallest face looked for (:data:`MIN_FACE_PX`, or
  0.8 % of a shorter picture's long side, at least :data:`MIN_FACE_FLOOR_PX`) is :data:`TILE_FACE_PX`
  pixels, about the smallest the detector finds reliably;
* each level halves the one below, until the level fits in one tile, so large faces that
  straddle the tiles of a finer level are whole in a coarser one;
* tiles overlap by a quarter of their side, more than the largest face a level is meant for;
* the boxes are mapped back to the picture and merged across tiles and levels with the
  detector's weighted non-maximum suppression;
* the landmark model then runs on each face's crop of the full-resolution picture.

An ordinary portrait, whose face the first pass finds large, costs nothing more.

Faces are ordered largest box first, and boxes of equal area (to the pixel) left to right, then
top to bottom: ``--face N``, ``imagetalk faces`` and the web page's numbers all use this order.
"""

from __future__ import annotations

import cv2
import numpy as np

from imagetalk.errors import FaceNotFoundError, ImageInputError
from imagetalk.face.detector import Detection, _iou, _weighted_nms
from imagetalk.types import FaceLandmarks

__all__ = ["list_faces", "order_faces", "DETECT_MAX_SIDE", "MIN_IMAGE_SIDE", "MIN_FACE_PX"]

#: Images with a side shorter than this hold too little face to fit a mask to.
MIN_IMAGE_SIDE = 64
#: The whole-image pass runs on a copy no longer than this; the models see 128-192 px anyway,
#: and a full-size 8000 px letterbox would cost hundreds of megabytes.
DETECT_MAX_SIDE = 1280
#: The smallest face (detector box side, pixels of the picture) the tile pass is meant to find ...
MIN_FACE_PX = 80
#: ... or, in a picture shorter than 10,000 px, 0.8 % of its long side, but never under this: so the
#: 4,096 px copy a 10,000 px photo is loaded as is searched as deep as the photo itself would be.
MIN_FACE_FLOOR_PX = 32
#: What :data:`MIN_FACE_PX` becomes in the tiles: the full-range detector found every such face
#: in our tests at 12 px of its 192 px input and missed some at 10.
TILE_FACE_PX = 13
#: The tile pass runs when the largest face found is shorter than this fraction of the picture's long side.
SMALL_FACE_FRACTION = 0.2
_TILE = 192
#: Tiles whose pixels vary less than this (standard deviation, levels of 255) are not searched.
_FLAT = 3.0
#: More than the largest face a level is for: bigger ones are whole in the next, coarser level.
_OVERLAP = 32


def _check_image_size(image_size: tuple[int, int]) -> None:
    width, height = image_size
    if min(width, height) < MIN_IMAGE_SIDE:
        raise ImageInputError(f"the image is only {width}x{height} pixels; a face needs at least "
                              f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}: give a larger picture")


def order_faces(faces: list[FaceLandmarks] | tuple[FaceLandmarks, ...]) -> tuple[FaceLandmarks, ...]:
    """Faces in the documented order: largest box first; equal areas (to the pixel) left to right, then top down.

    Parameters
    ----------
    faces : sequence of FaceLandmarks

    Returns
    -------
    tuple of FaceLandmarks
    """
    return tuple(sorted(faces, key=lambda f: (-round(f.box_px[2] * f.box_px[3]), round(f.box_px[0]),
                                              round(f.box_px[1]))))


def _halved(image: np.ndarray, scale: float) -> tuple[np.ndarray, int]:
    """The picture halved while it stays at least ``scale`` of its size, and by how much in all.

    An exact 2x ``INTER_AREA`` is OpenCV's fast path, about ten times quicker on a 60-megapixel
    photo than one resize by an odd factor; an odd last row or column is dropped to keep it exact.
    """
    factor = 1
    while 2 * factor * scale <= 1.0 and min(image.shape[:2]) >= 2 * _TILE:
        h, w = image.shape[:2]
        image = cv2.resize(image[: h - h % 2, : w - w % 2], (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        factor *= 2
    return image, factor


def _resized(base: np.ndarray, factor: int, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """``base`` (the picture shrunk ``factor`` times) at ``size``, and the per-axis scale back to the picture.

    INTER_AREA even where a bilinear shrink would be 15 ms quicker: on the first tile level that lost
    an 80 px face in a grey 10,000 px photo.
    """
    if (base.shape[1], base.shape[0]) != size:
        base_size = np.array([base.shape[1], base.shape[0]], dtype=np.float64)
        base = cv2.resize(base, size, interpolation=cv2.INTER_AREA)
        return base, factor * base_size / np.array(size, dtype=np.float64)
    return base, np.array([factor, factor], dtype=np.float64)


def _whole_image_pass(base: np.ndarray, factor: int, long_side: int) -> list[FaceLandmarks]:
    """``find_faces`` on a copy at most :data:`DETECT_MAX_SIDE` long, in the picture's pixels."""
    from imagetalk.face.landmarks import find_faces

    scale = min(1.0, DETECT_MAX_SIDE / long_side) * factor
    if 0.5 < scale <= 0.55:
        # A copy up to 10 % smaller sees the same faces (the detectors see 128-192 px of it), and an
        # exact halving is about ten times quicker than INTER_AREA by an odd factor.
        half, k = _halved(base, 0.5)
        if k == 2:
            base, factor, scale = half, 2 * factor, 1.0
    size = (max(1, round(base.shape[1] * scale)), max(1, round(base.shape[0] * scale)))
    small, back = _resized(base, factor, size) if scale < 1.0 else (base, np.array([factor, factor], float))
    return [FaceLandmarks(points_px=face.points_px * back, score=face.score,
                          box_px=(face.box_px[0] * back[0], face.box_px[1] * back[1],
                                  face.box_px[2] * back[0], face.box_px[3] * back[1]),
                          depth_px=None if face.depth_px is None else face.depth_px * float(np.sqrt(back.prod())))
            for face in find_faces(small)]


def _starts(length: int) -> list[int]:
    """Left (or top) edges of overlapping tiles covering ``length`` pixels."""
    if length <= _TILE:
        return [0]
    step = _TILE - _OVERLAP
    starts = list(range(0, length - _TILE, step))
    return starts + [length - _TILE]


def _tiles(level: np.ndarray, back: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The tiles of one level worth searching, each with its corner in the level and the scale back to the picture."""
    tiles = []
    for top in _starts(level.shape[0]):
        for left in _starts(level.shape[1]):
            tile = level[top:top + _TILE, left:left + _TILE]
            # Sky, walls and studio backdrops hold no face: a glance at every fourth pixel skips them.
            if tile[::4, ::4].std() >= _FLAT:
                tiles.append((tile, np.array([left, top], dtype=np.float64), back))
    return tiles


def _min_face_px(long_side: int) -> float:
    """The smallest face the tile pass looks for in a picture ``long_side`` pixels long."""
    return min(MIN_FACE_PX, max(MIN_FACE_FLOOR_PX, long_side / 125))


def _tile_detections(models, base: np.ndarray, factor: int, picture_size: tuple[int, int]) -> list[Detection]:
    """Full-range detections over a pyramid of tiles, merged, in the picture's pixels."""
    scale = min(1.0, TILE_FACE_PX / _min_face_px(max(picture_size)))
    size = (max(1, round(picture_size[0] * scale)), max(1, round(picture_size[1] * scale)))
    level, back = _resized(base, factor, size)
    tiles = []
    while True:
        tiles += _tiles(level, back)
        h, w = level.shape[:2]
        if max(h, w) <= _TILE or min(h, w) < 2:
            break
        # Each level halves the one below: a face too big for a finer level's tiles is whole in a coarser one.
        level = cv2.resize(level[: h - h % 2, : w - w % 2], (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        back = back * 2
    # All levels' tiles in one batch, so that both of the detector's threads stay busy to the end.
    boxes, keypoints, scores = [], [], []
    found = models.detect_many([tile for tile, _, _ in tiles], full_range=True)
    for (_tile, corner, scale), dets in zip(tiles, found, strict=True):
        for det in dets:
            x0y0 = (det.box_px[:2] + corner) * scale
            boxes.append([*x0y0, *(x0y0 + det.box_px[2:] * scale)])
            keypoints.append((det.keypoints_px + corner) * scale)
            scores.append(det.score)
    if not scores:
        return []
    merged = _weighted_nms(np.array(boxes), np.array(keypoints), np.array(scores), 0.3)
    return [Detection(box_px=np.array([b[0], b[1], b[2] - b[0], b[3] - b[1]]), keypoints_px=k, score=s)
            for b, k, s in merged]


def _sharpened(models, rgb: np.ndarray, det: Detection) -> Detection:
    """The detection found again on a crop three times its size at full resolution: a box as exact as for a big face.

    A tile saw the face at about :data:`TILE_FACE_PX` pixels, so its box is off by several pixels of
    the picture; in the crop the face is a third of the short-range detector's view, as it likes.
    """
    x, y, w, h = det.box_px
    side = 3 * max(w, h)
    x0, y0 = max(0, int(x + w / 2 - side / 2)), max(0, int(y + h / 2 - side / 2))
    crop = rgb[y0:y0 + int(side), x0:x0 + int(side)]
    corner = np.array([x0, y0], dtype=np.float64)
    for again in models.detect(crop):
        centre = again.box_px[:2] + again.box_px[2:] / 2 + corner
        if abs(centre - (det.box_px[:2] + det.box_px[2:] / 2)).max() < max(w, h) / 2:
            return Detection(box_px=np.array([*(again.box_px[:2] + corner), *again.box_px[2:]]),
                             keypoints_px=again.keypoints_px + corner, score=det.score)
    return det


def _tile_pass(rgb: np.ndarray, base: np.ndarray, factor: int, known: list[FaceLandmarks]) -> list[FaceLandmarks]:
    """Faces the tiles find that the whole-image pass did not, with landmarks on the full-resolution picture."""
    from imagetalk.face.landmarks import _models_lock, get_models

    models = get_models()
    found = []
    with _models_lock:
        detections = _tile_detections(models, base, factor, (rgb.shape[1], rgb.shape[0]))
        for det in detections:
            x, y, w, h = det.box_px
            corners = np.array([x, y, x + w, y + h])
            taken = [f.box_px for f in known + found]
            if taken and (_iou(corners, np.array([[a, b, a + c, b + d] for a, b, c, d in taken])) > 0.3).any():
                continue
            face = models.face_at(rgb, _sharpened(models, rgb, det))
            if face is not None:
                found.append(face)
    return found


def list_faces(image: np.ndarray, name: str = "the image") -> tuple[FaceLandmarks, ...]:
    """Every trusted face in the picture, small ones in big photos included, in the documented order.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB (grey and RGBA are accepted, as by ``find_faces``).
    name : str
        How to call the image in error messages.

    Returns
    -------
    tuple of FaceLandmarks
        In the pixels of ``image``; largest box first, equal areas left to right (see :func:`order_faces`).
        Index ``i`` of this tuple is what ``--face i`` picks.

    Raises
    ------
    ImageInputError
        If the image is smaller than :data:`MIN_IMAGE_SIDE` pixels on a side, or not an 8-bit image.
    FaceNotFoundError
        If no trusted face is found.

    Examples
    --------
    >>> import numpy as np
    >>> list_faces(np.full((200, 200, 3), 255, np.uint8))  # doctest: +SKIP
    Traceback (most recent call last):
    FaceNotFoundError: no face found in 'the image'; ...
    """
    height, width = image.shape[:2]
    _check_image_size((width, height))
    faces = _search(image)
    if not faces:
        raise FaceNotFoundError(f"no face found in {name!r}; fit the mask by hand with --box X,Y,W,H, "
                                "--points with the eyes and mouth corners, or --mask MASK.json")
    return order_faces(faces)


def _search(image: np.ndarray) -> list[FaceLandmarks]:
    """Both passes; the faces in no particular order."""
    from imagetalk.face.prepare import _to_rgb

    height, width = image.shape[:2]
    rgb = _to_rgb(image)
    long_side = max(width, height)
    # One chain of fast halvings serves both passes (the slow part on a huge photo).
    base, factor = _halved(rgb, max(min(1.0, DETECT_MAX_SIDE / long_side), TILE_FACE_PX / _min_face_px(long_side)))
    faces = _whole_image_pass(base, factor, long_side)
    largest = max((max(f.box_px[2], f.box_px[3]) for f in faces), default=0.0)
    # Only a big picture can hold a face the whole-image pass cannot see (about 15 % of its long side).
    if largest < SMALL_FACE_FRACTION * long_side and 0.15 * long_side > MIN_FACE_PX:
        faces += _tile_pass(rgb, base, factor, faces)
    return faces
