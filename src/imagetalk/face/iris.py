"""The iris of each eye: mediapipe's iris landmark model on photos, the darkest round blob on drawings.

The model (``iris_landmark.tflite``, see ``data/models/PROVENANCE.md``) reads a 64x64 RGB crop of one
eye, floats in [0, 1], as mediapipe's ``IrisLandmarkLandmarksToRoi`` and ``IrisLandmarkCpu`` graphs cut
it: a square centred between the eye corners, 2.3 times their distance on a side, turned so the corners
are level, the border replicated. It was trained on the eye on the image's left (the person's right,
mediapipe's "left eye", landmarks 33 and 133); the other eye is mirrored into it and its answer mirrored
back. It answers 71 eye-contour points and 5 iris points (centre, then four on the rim) in crop pixels.

A model answer is kept only if its centre is in the mask's eye opening, its radius is plausible for the
eye's width, and the picture agrees that the disc is darker than the white of the eye. Otherwise (mostly
drawings) the darkest round blob in the opening stands in (:mod:`imagetalk.face.blob`), or None when the
eye has none (a closed or line-only eye).
"""

from __future__ import annotations

import dataclasses
import threading

import cv2
import numpy as np

from imagetalk.face.blob import disc_contrast, find_blob
from imagetalk.face.generic import load_talk_mask
from imagetalk.face.landmarks import _quiet_stderr, _read_model
from imagetalk.types import FittedMask, Iris, TalkMask

__all__ = ["find_irises", "with_irises", "eye_outline", "release_model", "EYES", "RADIUS_RANGE"]

#: The mask's eye groups, in the order of ``FittedMask.irises``.
EYES = ("right_eye", "left_eye")
#: Which of them the model sees mirrored: it knows only the eye on the image's left.
_MIRRORED = {"right_eye": False, "left_eye": True}
#: Plausible iris radius over eye-corner distance. The six test photos, the astronaut and the demo face
#: give 0.16-0.22; a squint or a wide-open stare moves it a little either way.
RADIUS_RANGE = (0.12, 0.35)
#: How far (in eye widths) a model centre may lie outside the eye opening: the lids cover part of the iris.
_OUTSIDE_SLACK = 0.05
#: The picture must show the middle of the model's disc darker than the white of the eye around it
#: (:func:`~imagetalk.face.blob.disc_contrast`). The photos give 10-155 grey levels (10: a squint); a
#: closed drawn eye gives 0, and a disc on the white of a drawn eye less.
_MODEL_CONTRAST = 5.0
#: A blob this many grey levels darker than the eye's white around it is drawn, not photographed.
_DRAWN_CONTRAST = 100.0
_CROP_SCALE = 2.3
_INPUT = 64

_lock = threading.Lock()
_interpreter = None


def _model():
    """The iris interpreter, loaded once (a few milliseconds) on first use."""
    global _interpreter
    if _interpreter is None:
        from ai_edge_litert.interpreter import Interpreter

        with _quiet_stderr():
            it = Interpreter(model_content=_read_model("iris_landmark.tflite"), num_threads=1)
            it.allocate_tensors()
        _interpreter = it
    return _interpreter


def release_model() -> None:
    """Drop the iris interpreter; the next use loads it again (a few milliseconds)."""
    global _interpreter
    with _lock:
        _interpreter = None


def eye_outline(mask: FittedMask, name: str, generic: TalkMask | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One eye's opening and corners on a fitted mask.

    Parameters
    ----------
    mask : FittedMask
    name : str
        ``"right_eye"`` or ``"left_eye"``.
    generic : TalkMask, optional
        The generic mask whose groups to use; the packaged one by default.

    Returns
    -------
    poly : (N, 2) float array
        The opening's outline in image pixels: the upper lid, then the lower lid back.
    start, end : (2,) float arrays
        The corners, ordered along the face's x axis (image left to right for an upright face).
    """
    groups = (generic or load_talk_mask()).groups
    upper = mask.vertices_px[list(groups[f"{name}_upper"])]
    lower = mask.vertices_px[list(groups[f"{name}_lower"])]
    start, end = upper[0].astype(float), upper[-1].astype(float)
    if (end - start) @ [np.cos(mask.angle_rad), np.sin(mask.angle_rad)] < 0:
        start, end = end, start
    return np.vstack([upper, lower[::-1]]).astype(np.float64), start, end


def _run_model(image_rgb: np.ndarray, start: np.ndarray, end: np.ndarray, mirrored: bool
               ) -> tuple[tuple[float, float], float]:
    """The model's iris centre and radius in image pixels, for the eye between ``start`` and ``end``."""
    along = end - start
    dist = float(np.hypot(*along))
    x_axis = along / dist
    y_axis = np.array([-x_axis[1], x_axis[0]])
    centre = (start + end) / 2
    half = _CROP_SCALE * dist / 2
    src = np.float32([centre - half * (x_axis + y_axis), centre + half * (x_axis - y_axis),
                      centre - half * (x_axis - y_axis)])
    n = float(_INPUT)
    # Mirroring is part of the affine map, so mapping back through its inverse un-mirrors the answer too.
    dst = np.float32([[n, 0], [0, 0], [n, n]] if mirrored else [[0, 0], [n, 0], [0, n]])
    fwd = cv2.getAffineTransform(src, dst)
    crop = cv2.warpAffine(np.ascontiguousarray(image_rgb[..., :3]), fwd, (_INPUT, _INPUT), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE)
    with _lock:
        it = _model()
        it.set_tensor(it.get_input_details()[0]["index"], (crop.astype(np.float32) / 255.0)[None])
        it.invoke()
        iris = next(it.get_tensor(d["index"]) for d in it.get_output_details() if d["shape"][-1] == 15)
    pts = iris.reshape(5, 3)[:, :2].astype(np.float64)
    inv = cv2.invertAffineTransform(fwd)
    pts = pts @ inv[:, :2].T + inv[:, 2]
    radius = float(np.mean(np.hypot(*(pts[1:] - pts[0]).T)))
    return (float(pts[0, 0]), float(pts[0, 1])), radius


def _plausible(centre: tuple[float, float], radius: float, poly: np.ndarray, dist: float) -> bool:
    """Centre in (or just outside) the opening and radius within :data:`RADIUS_RANGE` of the eye's width."""
    if not (np.isfinite(centre).all() and np.isfinite(radius)):
        return False
    inside = cv2.pointPolygonTest(poly.astype(np.float32), (float(centre[0]), float(centre[1])), True)
    return inside >= -_OUTSIDE_SLACK * dist and RADIUS_RANGE[0] <= radius / dist <= RADIUS_RANGE[1]


def find_iris(image_rgb: np.ndarray, mask: FittedMask, name: str, generic: TalkMask | None = None
              ) -> Iris | None:
    """One eye's iris (see :func:`find_irises`)."""
    poly, start, end = eye_outline(mask, name, generic)
    dist = float(np.hypot(*(end - start)))
    if not dist >= 4:  # an eye a few pixels wide has no iris to move
        return None
    centre, radius = _run_model(image_rgb, start, end, _MIRRORED[name])
    blob = find_blob(image_rgb, poly, dist)
    if _plausible(centre, radius, poly, dist) and disc_contrast(image_rgb, poly, centre, radius) >= _MODEL_CONTRAST:
        # A drawn iris stands out far more than any photo's; where the model, trained on photos, puts
        # its centre off such a disc or sizes it otherwise, the disc is the iris (a cartoon's big eye).
        drawn = blob is not None and blob[2] >= _DRAWN_CONTRAST
        if not (drawn and (np.hypot(centre[0] - blob[0][0], centre[1] - blob[0][1]) > 0.5 * blob[1]
                           or not 0.75 <= radius / blob[1] <= 1.33)):
            return Iris(centre_px=centre, radius_px=radius, source="model")
    if blob is None:
        return None
    return Iris(centre_px=blob[0], radius_px=blob[1], source="blob")


def find_irises(image_rgb: np.ndarray, mask: FittedMask, generic: TalkMask | None = None
                ) -> tuple[Iris | None, Iris | None]:
    """Find the iris of each eye of a fitted mask.

    Parameters
    ----------
    image_rgb : (H, W, 3) uint8 array
        The picture the mask is fitted to.
    mask : FittedMask
        Its ``right_eye`` and ``left_eye`` groups say where the eyes are.
    generic : TalkMask, optional
        The generic mask whose groups to use; the packaged one by default.

    Returns
    -------
    (Iris or None, Iris or None)
        The ``right_eye``'s then the ``left_eye``'s (the person's right eye is on the image's left):
        ``source="model"`` from the iris model, ``"blob"`` from the darkest round blob (drawings), None
        for an eye with neither (closed, or drawn as a line).
    """
    right, left = (find_iris(image_rgb, mask, name, generic) for name in EYES)
    return right, left


def with_irises(image_rgb: np.ndarray, mask: FittedMask, generic: TalkMask | None = None) -> FittedMask:
    """``mask`` with its irises found, unless it has them already (a mask file may store them by hand).

    Parameters
    ----------
    image_rgb : (H, W, 3) uint8 array
    mask : FittedMask
    generic : TalkMask, optional

    Returns
    -------
    FittedMask
        The same mask, or a copy whose ``irises`` are :func:`find_irises`.
    """
    if mask.irises:
        return mask
    return dataclasses.replace(mask, irises=find_irises(image_rgb, mask, generic))
