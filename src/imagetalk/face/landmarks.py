"""Face landmarks from mediapipe's face models, run with ai-edge-litert.

This re-implements, in numpy and OpenCV, the parts of mediapipe's
``face_landmark_front_cpu`` graph that a still image needs:

1. BlazeFace detection (short range, 128x128; full range, 192x192, as a
   fallback for small faces in wide shots): SSD anchors, box and keypoint
   decoding, sigmoid scores, weighted non-maximum suppression.
2. The region of interest for each face: the detector box centre, rotated so
   the eye line (detector keypoints 0 -> 1) is horizontal, scaled 1.5x and
   made square on its long side.
3. The 468-point face mesh on a 192x192 crop of that region, mapped back to
   the image with the inverse of the crop's affine transform; then once more
   on the crop the mesh itself gives (FaceLandmarkLandmarksToRoi), as
   mediapipe's tracking would on the next video frame.

mediapipe itself is not a dependency: its model files ship in
``imagetalk/data/models`` (see ``PROVENANCE.md`` there).

Drawings are harder than photos for these models, so :func:`find_faces` tries
a few rescue variants of the image (white margin, shrunk copy, grey with more
contrast) when the image as it is gives no trusted face.

The maths around the models lives beside this module: the detector's anchors,
decoding and suppression in :mod:`imagetalk.face.detector`, the image's
preparation and its rescue variants in :mod:`imagetalk.face.prepare`.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from importlib import resources

import cv2
import numpy as np
from ai_edge_litert.interpreter import Interpreter

from imagetalk.face.detector import FULL_RANGE, SHORT_RANGE, Detection, _anchors, _decode, _DetectorSpec
from imagetalk.face.detector import KEYPOINTS as KEYPOINTS  # importable from here, as it always was
from imagetalk.face.prepare import _map_back, _to_rgb, _variants
from imagetalk.face.search import order_faces
from imagetalk.types import FaceLandmarks

__all__ = ["find_faces", "FaceMeshModels", "Detection", "get_models", "release_models"]

NUM_LANDMARKS = 468
LANDMARK_INPUT = 192
#: Faces whose landmark model says "face present" below this are not trusted.
MIN_PRESENCE = 0.5


# --------------------------------------------------------------------------- models


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the runtime's C-level "Created TensorFlow Lite XNNPACK delegate" line.

    It is written straight to file descriptor 2, so Python-level redirection
    cannot catch it; users of the command line should not see it.
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        yield
        return
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _read_model(name: str) -> bytes:
    """Bytes of a model in package data (works from a zip or wheel too)."""
    # One segment per step: on a namespace package joinpath takes only one.
    return (resources.files("imagetalk") / "data" / "models" / name).read_bytes()


class FaceMeshModels:
    """The face detectors and the face-mesh model, with the maths around them.

    Build it once (see :func:`get_models`): loading the interpreters costs far
    more than running them. An instance is not thread-safe; use a lock or one
    instance per thread.

    Parameters
    ----------
    num_threads : int, optional
        CPU threads for each interpreter; by default two, or one on a one-core machine.
    """

    def __init__(self, num_threads: int | None = None) -> None:
        # Two threads nearly halve every model's run on a 2-core machine (full-range detector 3.9 -> 2.1 ms,
        # mesh 1.45 -> 0.8 ms); the models are too small to gain much from more.
        self._num_threads = num_threads or max(1, min(2, os.cpu_count() or 1))
        self._detectors: dict[str, tuple[Interpreter, np.ndarray]] = {}
        # Single-threaded detectors for detect_many, loaded on first use.
        self._workers: dict[str, list[tuple[Interpreter, np.ndarray]]] = {}
        self._mesh = self._interpreter("face_landmark.tflite")

    def _interpreter(self, name: str, threads: int | None = None) -> Interpreter:
        with _quiet_stderr():
            it = Interpreter(model_content=_read_model(name), num_threads=threads or self._num_threads)
            it.allocate_tensors()
        return it

    def _detector(self, spec: _DetectorSpec) -> tuple[Interpreter, np.ndarray]:
        # The full-range model is only a fallback: load it on first use.
        if spec.file not in self._detectors:
            self._detectors[spec.file] = (self._interpreter(spec.file), _anchors(spec))
        return self._detectors[spec.file]

    # ------------------------------------------------------------------ detection

    def detect(self, image_rgb: np.ndarray, full_range: bool = False) -> list[Detection]:
        """Run a BlazeFace detector.

        Parameters
        ----------
        image_rgb : (H, W, 3) uint8 array
            The image.
        full_range : bool
            Use the 192x192 full-range model (small faces far away) instead of
            the 128x128 short-range one (faces within about 2 m of a camera).

        Returns
        -------
        list of Detection
            Best score first.
        """
        spec = FULL_RANGE if full_range else SHORT_RANGE
        return _run_detector(*self._detector(spec), spec, image_rgb)

    def detect_many(self, images: list[np.ndarray], full_range: bool = False) -> list[list[Detection]]:
        """:meth:`detect` on each image, shared out between two interpreters in two threads.

        The multi-scale search runs the detector on some 85 tiles of a big photo. One interpreter with
        two threads syncs the two at every layer of a small model, which a busy machine punishes; two
        single-threaded interpreters on alternate tiles do not wait for each other (the runtime lets
        go of the GIL while it runs).

        Parameters
        ----------
        images : list of (H, W, 3) uint8 arrays
        full_range : bool
            As for :meth:`detect`.

        Returns
        -------
        list of list of Detection
            One list per image, in the order given.
        """
        spec = FULL_RANGE if full_range else SHORT_RANGE
        if spec.file not in self._workers:
            self._workers[spec.file] = [(self._interpreter(spec.file, threads=1), _anchors(spec))
                                        for _ in range(max(1, min(2, os.cpu_count() or 1)))]
        workers = self._workers[spec.file]
        found: list[list[Detection]] = [[] for _ in images]

        def work(k: int) -> None:
            for i in range(k, len(images), len(workers)):
                found[i] = _run_detector(*workers[k], spec, images[i])

        with ThreadPoolExecutor(len(workers)) as pool:
            list(pool.map(work, range(len(workers))))
        return found

    # ------------------------------------------------------------------ landmarks

    @staticmethod
    def roi_from_detection(det: Detection) -> tuple[np.ndarray, float, np.ndarray]:
        """The face-mesh crop for a detection, as in FaceDetectionFrontDetectionToRoi.

        Returns
        -------
        centre_px : (2,) float array
        side_px : float
            Side of the square crop.
        x_axis : (2,) float array
            Unit vector of the crop's x axis in the image (along the eye line).
        """
        x, y, w, h = det.box_px
        centre = np.array([x + w / 2, y + h / 2])
        eye_line = det.keypoints_px[1] - det.keypoints_px[0]
        norm = float(np.hypot(*eye_line))
        x_axis = eye_line / norm if norm > 1e-6 else np.array([1.0, 0.0])
        # Scale 1.5x then square on the long side, so the whole head with some
        # margin is in the crop, as the mesh model was trained.
        side = 1.5 * max(w, h)
        return centre, side, x_axis

    def landmarks(
        self, image_rgb: np.ndarray, centre: np.ndarray, side: float, x_axis: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """Run the face mesh on one rotated square crop.

        Parameters
        ----------
        image_rgb : (H, W, 3) uint8 array
        centre, side, x_axis
            The crop, as from :meth:`roi_from_detection`.

        Returns
        -------
        points_px : (468, 3) float64 array
            x, y in image pixels; z in crop pixels scaled to image pixels.
        presence : float
            The model's face-presence score in [0, 1].
        """
        y_axis = np.array([-x_axis[1], x_axis[0]])  # x axis turned 90 deg clockwise (y is down)
        half = side / 2
        src = np.float32(
            [
                centre - half * x_axis - half * y_axis,
                centre + half * x_axis - half * y_axis,
                centre - half * x_axis + half * y_axis,
            ]
        )
        n = LANDMARK_INPUT
        dst = np.float32([[0, 0], [n, 0], [0, n]])
        fwd = cv2.getAffineTransform(src, dst)
        # Replicate the border as mediapipe's ImageToTensor does: a black frame
        # around a face near the image edge would look like hair or a shadow.
        crop = cv2.warpAffine(image_rgb, fwd, (n, n), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        tensor = (crop.astype(np.float32) / 255.0)[None]
        mesh = self._mesh
        mesh.set_tensor(mesh.get_input_details()[0]["index"], tensor)
        mesh.invoke()
        outs = [mesh.get_tensor(d["index"]).reshape(-1) for d in mesh.get_output_details()]
        coords = next(o for o in outs if o.size == NUM_LANDMARKS * 3).astype(np.float64)
        flag = float(next(o for o in outs if o.size == 1)[0])
        presence = 1.0 / (1.0 + np.exp(-np.clip(flag, -100.0, 100.0)))

        pts = coords.reshape(NUM_LANDMARKS, 3)
        inv = cv2.invertAffineTransform(fwd)
        xy = pts[:, :2] @ inv[:, :2].T + inv[:, 2]
        z = pts[:, 2:] * (side / n)
        return np.hstack([xy, z]), float(presence)

    @staticmethod
    def roi_from_landmarks(points_px: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """The face-mesh crop around a fitted mesh, as in FaceLandmarkLandmarksToRoi.

        Rotation from landmark 33 to 263 (the outer eye corners); the centre and
        size come from the landmarks' axis-aligned bounding box, scaled 1.5x and
        square on the long side.

        Returns
        -------
        centre_px, side_px, x_axis
            As :meth:`roi_from_detection`.
        """
        xy = points_px[:, :2]
        eye_line = xy[263] - xy[33]
        norm = float(np.hypot(*eye_line))
        x_axis = eye_line / norm if norm > 1e-6 else np.array([1.0, 0.0])
        # Axis-aligned like mediapipe's, not in the rotated frame: a tilted face
        # then gets a little more margin, which is what the model saw in tracking.
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return (lo + hi) / 2, float(1.5 * max(hi - lo)), x_axis

    def faces(
        self, image_rgb: np.ndarray, full_range: bool = False, refine: bool = True
    ) -> list[FaceLandmarks]:
        """Detect faces and fit the mesh to each; keep those the mesh trusts.

        Parameters
        ----------
        image_rgb : (H, W, 3) uint8 array
        full_range : bool
            Which detector to use, see :meth:`detect`.
        refine : bool
            Run the mesh a second time on the crop its own first result gives.
            mediapipe does the same from the second video frame on (landmark
            tracking); on a still image it centres and rotates the crop better
            than the coarse detector box does, which matters most for drawings.

        Returns
        -------
        list of FaceLandmarks
            In detection order, presence >= :data:`MIN_PRESENCE` only.
        """
        found = [self.face_at(image_rgb, det, refine) for det in self.detect(image_rgb, full_range=full_range)]
        return [face for face in found if face is not None]

    def face_at(self, image_rgb: np.ndarray, det: Detection, refine: bool = True) -> FaceLandmarks | None:
        """Fit the mesh to one detection; ``None`` if the mesh does not trust it (see :meth:`faces`).

        Parameters
        ----------
        image_rgb : (H, W, 3) uint8 array
            The image the detection's pixels are in (full resolution is fine: only the crop is read).
        det : Detection
        refine : bool
            As for :meth:`faces`.

        Returns
        -------
        FaceLandmarks or None
        """
        pts, presence = self.landmarks(image_rgb, *self.roi_from_detection(det))
        if presence < MIN_PRESENCE:
            return None
        if refine:
            pts2, presence2 = self.landmarks(image_rgb, *self.roi_from_landmarks(pts))
            # Keep the first fit if the second crop lost the face.
            if presence2 >= MIN_PRESENCE:
                pts, presence = pts2, presence2
        return FaceLandmarks(points_px=pts[:, :2].copy(), score=presence, box_px=tuple(float(v) for v in det.box_px),
                             depth_px=pts[:, 2].copy())


def _run_detector(interp: Interpreter, anchors: np.ndarray, spec: _DetectorSpec, image_rgb: np.ndarray
                  ) -> list[Detection]:
    """One BlazeFace run on ``image_rgb``, letterboxed to the model's square input (see ``detect``)."""
    size = spec.input_size
    h, w = image_rgb.shape[:2]
    # Letterbox to a square, as mediapipe does (keep_aspect_ratio), so faces keep their shape; the
    # padding is cut off again when mapping back.
    side = max(h, w)
    to_input = np.array([1.0, 1.0])
    if side > size:
        # A big image is shrunk first and padded after: the same input but for the edge row, without
        # a full-size square (11 MB for a 1920 px one). INTER_AREA: bilinear would alias thin lines.
        fit = (max(1, round(w * size / side)), max(1, round(h * size / side)))
        image_rgb = cv2.resize(image_rgb, fit, interpolation=cv2.INTER_AREA)
        to_input = np.array([fit[0] / w, fit[1] / h])
        h, w, side = fit[1], fit[0], size
    top, left = (side - h) // 2, (side - w) // 2
    small = image_rgb
    if (h, w) != (size, size):
        small = cv2.copyMakeBorder(
            image_rgb, top, side - h - top, left, side - w - left, cv2.BORDER_CONSTANT, value=(0, 0, 0)
        )
        if side != size:
            small = cv2.resize(small, (size, size), interpolation=cv2.INTER_LINEAR)
    tensor = (small.astype(np.float32) / 127.5 - 1.0)[None]
    interp.set_tensor(interp.get_input_details()[0]["index"], tensor)
    interp.invoke()
    outs = [interp.get_tensor(d["index"])[0] for d in interp.get_output_details()]
    raw = next(o for o in outs if o.shape[-1] == 16).astype(np.float64)
    logits = next(o for o in outs if o.shape[-1] == 1)[:, 0].astype(np.float64)
    found = _decode(raw, logits, anchors, spec, side, left, top)
    if (to_input == 1.0).all():
        return found
    return [Detection(box_px=det.box_px / np.tile(to_input, 2), keypoints_px=det.keypoints_px / to_input,
                      score=det.score) for det in found]


_models: FaceMeshModels | None = None
_models_lock = threading.Lock()


def get_models() -> FaceMeshModels:
    """The shared :class:`FaceMeshModels`, loaded on first call.

    Returns
    -------
    FaceMeshModels
    """
    global _models
    with _models_lock:
        if _models is None:
            _models = FaceMeshModels()
        return _models


def release_models() -> None:
    """Drop the shared :class:`FaceMeshModels` (their interpreters); the next :func:`find_faces` loads them again.

    For a process that will not look for faces again, e.g. ``imagetalk say`` once the mask is fitted.
    """
    global _models
    with _models_lock:
        _models = None


def find_faces(image_rgb: np.ndarray) -> tuple[FaceLandmarks, ...]:
    """Find faces and their 468 mediapipe face-mesh landmarks.

    The image is tried as it is first; if no face is trusted, rescue variants
    follow in order (white margin, shrunk copy, grey with local contrast, the
    full-range detector for small faces) and the first that finds a face wins.
    A face is trusted when the landmark model's presence score is at least 0.5.

    Parameters
    ----------
    image_rgb : (H, W, 3) uint8 array
        RGB image. HxW grey and HxWx4 RGBA (composited on white) are accepted too.

    Returns
    -------
    tuple of FaceLandmarks
        Largest face (by detector box area) first, equal areas left to right
        (:func:`~imagetalk.face.search.order_faces`); empty if none was found.
        ``points_px`` is (468, 2) float64 in the given image's pixels, ``score``
        the landmark presence, ``box_px`` the detector box ``(x, y, w, h)``.

    Raises
    ------
    ImageInputError
        If the array is not an 8-bit image of a usable shape.
    """
    rgb = _to_rgb(image_rgb)
    models = get_models()
    for _name, img, scale, offset, full_range in _variants(rgb):
        with _models_lock:
            faces = models.faces(img, full_range=full_range)
        if faces:
            mapped = [_map_back(f, scale, offset) for f in faces]
            return order_faces(mapped)
    return ()
