"""The generic Talk Mask, its expression pool, and fitting it to one image.

The mask lives in its own coordinate system: the bounding box of its face
vertices spans [0, 1] x [0, 1]. A fitted mask records where that box lies in
the image (its base and size in normalized image coordinates, paper Figure 2)
and the face's roll, so that expression offsets stored in mask coordinates
can be turned into pixels for any face (paper §2.1, §5.2).
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
from importlib import resources

import cv2
import numpy as np

from imagetalk.errors import FaceNotFoundError, ImageInputError, MaskFileError, SettingsError
from imagetalk.face.edit import drag_fitted, drag_with_force, fitted_box, move_box, move_vertex
from imagetalk.face.schema import load_schema, schema_errors
from imagetalk.files import atomic_path, read_json
from imagetalk.types import ExpressionPool, FaceLandmarks, FittedMask, TalkMask

__all__ = [
    "load_talk_mask",
    "load_expressions",
    "load_expression_classes",
    "load_user_expressions",
    "locate_face",
    "fit_image",
    "fit_to_landmarks",
    "fit_to_box",
    "fit_to_points",
    "parse_points",
    "move_box",
    "fitted_box",
    "drag_with_force",
    "drag_fitted",
    "move_vertex",
    "expression_to_image",
    "save_fitted_mask",
    "load_fitted_mask",
    "signed_areas",
    "MIN_IMAGE_SIDE",
    "DETECT_MAX_SIDE",
]

log = logging.getLogger(__name__)

#: Images with a side shorter than this hold too little face to fit a mask to.
MIN_IMAGE_SIDE = 64
#: Landmarks are found on a copy no longer than this; the models see 128-192 px anyway,
#: and a full-size 8000 px letterbox would cost hundreds of megabytes.
DETECT_MAX_SIDE = 1280

_MASK_FORMAT = "imagetalk.talk_mask"
_POOL_FORMAT = "imagetalk.expressions"
_FITTED_FORMAT = "imagetalk.fitted_mask"
_FITTED_VERSION = 2
_FITTED_SCHEMA = "fitted_mask.schema.json"
#: mediapipe landmarks of the four points ``--points`` gives: the eye centres are the
#: means of each eye's corners; 61 and 291 are the subject's right and left mouth corners.
_RIGHT_EYE = (33, 133)
_LEFT_EYE = (263, 362)
_MOUTH_RIGHT = 61
_MOUTH_LEFT = 291

# Upper and lower inner-lip landmarks that face each other, left to right;
# a closed mouth may put them in the wrong order by a fraction of a pixel.
_INNER_LIP_PAIRS = ((191, 95), (80, 88), (81, 178), (82, 87), (13, 14), (312, 317), (311, 402),
                    (310, 318), (415, 324))
#: A mouth whose inner lips are less than this fraction of its width apart counts as closed.
_CLOSED_MOUTH_GAP = 0.12
_EYELID_PAIRS = ((246, 7), (161, 144), (159, 145), (157, 153), (173, 155),
                 (466, 249), (388, 373), (386, 374), (384, 380), (398, 382))


@functools.lru_cache(maxsize=8)
def _data_text(name: str) -> str:
    # Package data never changes while running: read each file once, however many faces are posed.
    return resources.files("imagetalk").joinpath("data", name).read_text(encoding="utf-8")


def load_talk_mask() -> TalkMask:
    """The generic Talk Mask shipped with the package.

    Returns
    -------
    TalkMask
        Vertices in mask coordinates, fixed triangles and named vertex groups.

    Examples
    --------
    >>> mask = load_talk_mask()
    >>> len(mask.vertices) < 200 and len(mask.triangles) < 350
    True
    """
    raw = json.loads(_data_text("talk_mask.json"))
    if raw.get("format") != _MASK_FORMAT:
        raise MaskFileError("the packaged Talk Mask is damaged; reinstall imagetalk")
    return TalkMask(
        vertices=np.asarray(raw["vertices"], dtype=np.float64),
        triangles=np.asarray(raw["triangles"], dtype=np.int32),
        landmark_ids=np.asarray(raw["landmark_ids"], dtype=np.int32),
        roles=np.asarray(raw["roles"]),
        groups={name: tuple(ids) for name, ids in raw["groups"].items()},
    )


def load_expressions() -> ExpressionPool:
    """The expression pool shipped with the package (paper §2.1).

    Returns
    -------
    ExpressionPool
        Per-vertex offsets in mask coordinates for each mouth shape and the blink.
    """
    raw = json.loads(_data_text("expressions.json"))
    if raw.get("format") != _POOL_FORMAT:
        raise MaskFileError("the packaged expression pool is damaged; reinstall imagetalk")
    return ExpressionPool({name: np.asarray(v, dtype=np.float64) for name, v in raw["expressions"].items()})


def load_user_expressions(path: str | os.PathLike[str], base: ExpressionPool) -> ExpressionPool:
    """``base`` with the expressions of a user pool file (as saved by the web app's expression editor) on top.

    Raises
    ------
    MaskFileError
        If the file is missing, not JSON, of another format, or its offsets do
        not match the Talk Mask's vertices or are not finite.
    """
    name = str(path)
    raw = read_json(path, MaskFileError, "expression pool", "save one from the web app's expression editor",
                    "save it again")
    if not isinstance(raw, dict) or raw.get("format") != _POOL_FORMAT or not isinstance(raw.get("expressions"),
                                                                                        dict):
        raise MaskFileError(f"{name!r} is not an Image Talk expression pool (format {_POOL_FORMAT!r} with "
                            "\"expressions\"); save one from the web app's expression editor")
    shape = next(iter(base.offsets.values())).shape
    merged = dict(base.offsets)
    for key, value in raw["expressions"].items():
        try:
            offsets = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            offsets = np.zeros(0)
        if offsets.shape != shape or not np.isfinite(offsets).all():
            raise MaskFileError(f"expression {key!r} in {name!r} needs {shape[0]} finite (dx, dy) offsets; save "
                                "the pool again")
        merged[str(key)] = offsets
    return ExpressionPool(merged)


def load_expression_classes() -> dict[str, tuple[str, ...]]:
    """Labels of the expression pool grouped into classes (paper §3.2).

    A class names the key frames a viseme script can use for it, e.g.
    ``"a": ("open",)``, ``"u": ("round_close",)``, ``"emotion": ("happy", ...)``.

    Returns
    -------
    dict of str to tuple of str
        Every label named is in :func:`load_expressions`.
    """
    raw = json.loads(_data_text("expressions.json"))
    return {name: tuple(labels) for name, labels in raw.get("classes", {}).items()}


def _check_image_size(image_size: tuple[int, int]) -> None:
    width, height = image_size
    if min(width, height) < MIN_IMAGE_SIDE:
        raise ImageInputError(f"the image is only {width}x{height} pixels; a face needs at least "
                              f"{MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE}: give a larger picture")


def locate_face(image: np.ndarray, face_index: int = 0, name: str = "the image") -> FaceLandmarks:
    """Face landmarks of one face, found on a copy at most :data:`DETECT_MAX_SIDE` pixels long.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB (grey and RGBA are accepted, as by ``find_faces``).
    face_index : int
        Which face, largest first.
    name : str
        How to call the image in error messages.

    Returns
    -------
    FaceLandmarks
        In the pixels of ``image`` itself. Only faces whose presence score is at
        least the landmark model's threshold (0.5) are trusted.

    Raises
    ------
    ImageInputError
        If the image is smaller than :data:`MIN_IMAGE_SIDE` pixels on a side.
    FaceNotFoundError
        If no trusted face is found.
    SettingsError
        If ``face_index`` asks for a face that is not there.
    """
    # Imported here so that loading the mask (and the tests of pure geometry) needs no model.
    from imagetalk.face.landmarks import find_faces

    height, width = image.shape[:2]
    _check_image_size((width, height))
    scale = min(1.0, DETECT_MAX_SIDE / max(width, height))
    small = image
    if scale < 1.0:
        size = (max(1, round(width * scale)), max(1, round(height * scale)))
        small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    faces = find_faces(small)
    if not faces:
        raise FaceNotFoundError(f"no face found in {name!r}; fit the mask by hand with --box X,Y,W,H, "
                                "--points with the eyes and mouth corners, or --mask MASK.json")
    if not 0 <= face_index < len(faces):
        raise SettingsError(f"--face {face_index} asked for, but only {len(faces)} face(s) found in {name!r}; "
                            f"use 0 to {len(faces) - 1}")
    face = faces[face_index]
    if scale == 1.0:
        return face
    # Map back with the per-axis scale actually applied (rounding changed it slightly).
    factor = np.array([width / small.shape[1], height / small.shape[0]])
    x, y, w, h = face.box_px
    return FaceLandmarks(points_px=face.points_px * factor, score=face.score,
                         box_px=(x * factor[0], y * factor[1], w * factor[0], h * factor[1]))


def fit_image(mask: TalkMask, image: np.ndarray, face_index: int = 0, name: str = "the image") -> FittedMask:
    """Automatic fitting: find the face's landmarks and fit the mask to them.

    Parameters
    ----------
    mask : TalkMask
    image : (H, W, 3) uint8 array
    face_index : int
        Which face, largest first.
    name : str
        How to call the image in error messages.

    Returns
    -------
    FittedMask

    Raises
    ------
    ImageInputError, FaceNotFoundError, SettingsError
        As :func:`locate_face`.
    """
    landmarks = locate_face(image, face_index, name)
    return fit_to_landmarks(mask, landmarks, (image.shape[1], image.shape[0]))


def signed_areas(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Twice the signed area of each triangle; positive means counter-clockwise on screen.

    Parameters
    ----------
    vertices : (V, 2) float array
        Positions with y pointing down.
    triangles : (T, 3) int array

    Returns
    -------
    (T,) float array
    """
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    # With y down, a counter-clockwise triangle on screen has a negative cross product.
    return -((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _rotation(angle: float) -> np.ndarray:
    cos, sin = math.cos(angle), math.sin(angle)
    return np.array([[cos, -sin], [sin, cos]])


def _frame(face_px: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Origin and size of the face box in the face's own (unrolled) axes."""
    unrolled = face_px @ _rotation(-angle).T
    low = unrolled.min(axis=0)
    return low, unrolled.max(axis=0) - low


def _mask_to_image(mask_xy: np.ndarray, origin: np.ndarray, size: np.ndarray, angle: float) -> np.ndarray:
    return (origin + mask_xy * size) @ _rotation(angle).T


def _clamp_face(vertices_px: np.ndarray, face: np.ndarray, image_size: tuple[int, int], what: str) -> np.ndarray:
    """Face vertices pulled into the image, with a warning; guard vertices may stay outside.

    A face vertex beyond the frame (a chin cut off by the picture's edge) would
    sample texture that does not exist.
    """
    width, height = image_size
    limit = np.array([width - 1, height - 1], dtype=np.float64)
    clamped = np.clip(vertices_px, 0.0, limit)
    outside = face & (clamped != vertices_px).any(axis=1)
    if not outside.any():
        return vertices_px
    log.warning("%s: %d face vertices lay outside the %dx%d image and were moved to its edge", what,
                int(outside.sum()), width, height)
    result = vertices_px.copy()
    result[outside] = clamped[outside]
    return result


def _fitted(vertices_px: np.ndarray, mask: TalkMask, image_size: tuple[int, int], origin: np.ndarray,
            size: np.ndarray, angle: float, source: str) -> FittedMask:
    width, height = image_size
    vertices_px = _clamp_face(vertices_px, mask.roles == "face", image_size, f"{source} fit")
    base_px = origin @ _rotation(angle).T
    return FittedMask(
        vertices_px=vertices_px,
        triangles=mask.triangles,
        image_size_px=(int(width), int(height)),
        base_norm=(float(base_px[0] / width), float(base_px[1] / height)),
        size_norm=(float(size[0] / width), float(size[1] / height)),
        angle_rad=float(angle),
        source=source,
    )


def _untangle_pairs(points: np.ndarray, mask: TalkMask, angle: float) -> None:
    """Put lower lips and lids below their upper partners, in place (in the face's axes)."""
    index = {int(lm): i for i, lm in enumerate(mask.landmark_ids) if lm >= 0}
    rot_back = _rotation(-angle)
    for upper_lm, lower_lm in _INNER_LIP_PAIRS + _EYELID_PAIRS:
        if upper_lm not in index or lower_lm not in index:
            continue
        upper, lower = index[upper_lm], index[lower_lm]
        up, low = rot_back @ points[upper], rot_back @ points[lower]
        if low[1] < up[1]:
            middle_y = (low[1] + up[1]) / 2
            up[1] = low[1] = middle_y
            points[upper] = _rotation(angle) @ up
            points[lower] = _rotation(angle) @ low


def _close_slightly_open_lips(points: np.ndarray, mask: TalkMask, angle: float) -> None:
    """Treat a mouth that is open by a sliver as closed, in place.

    Landmark models often leave a small gap between the inner lips of a closed
    mouth. Closing it in the mask gives that strip of lip to the lip triangles,
    so the lips keep their colour when they part and the mouth interior is
    drawn only where the mouth really opens.
    """
    index = {int(lm): i for i, lm in enumerate(mask.landmark_ids) if lm >= 0}
    if not all(lm in index for pair in _INNER_LIP_PAIRS for lm in pair) or 61 not in index or 291 not in index:
        return
    rot_back = _rotation(-angle)
    width = abs((rot_back @ (points[index[291]] - points[index[61]]))[0])
    gaps = [(rot_back @ (points[index[low]] - points[index[up]]))[1] for up, low in _INNER_LIP_PAIRS]
    if max(gaps) < _CLOSED_MOUTH_GAP * width:
        for upper_lm, lower_lm in _INNER_LIP_PAIRS:
            upper, lower = index[upper_lm], index[lower_lm]
            points[upper] = points[lower] = (points[upper] + points[lower]) / 2


def fit_to_landmarks(mask: TalkMask, landmarks: FaceLandmarks, image_size: tuple[int, int]) -> FittedMask:
    """Fit the Talk Mask to a face from its landmarks (automatic fitting).

    Every face vertex follows its landmark. The guard ring, which keeps the
    background still, is placed from the generic mask through the face's box
    and roll, and pushed outward wherever it would fold a triangle.

    Parameters
    ----------
    mask : TalkMask
        The generic mask.
    landmarks : FaceLandmarks
        468 face landmarks in image pixels.
    image_size : (int, int)
        ``(width, height)`` of the image.

    Returns
    -------
    FittedMask
    """
    points = landmarks.points_px
    face = mask.landmark_ids >= 0
    vertices = np.empty_like(mask.vertices)
    vertices[face] = points[mask.landmark_ids[face]]
    right_eye = points[[33, 133]].mean(axis=0)
    left_eye = points[[263, 362]].mean(axis=0)
    angle = math.atan2(left_eye[1] - right_eye[1], left_eye[0] - right_eye[0])
    _untangle_pairs(vertices, mask, angle)
    _close_slightly_open_lips(vertices, mask, angle)
    origin, size = _frame(vertices[face], angle)
    placed = ~face
    centre = vertices[face].mean(axis=0)
    guard = _mask_to_image(mask.vertices[placed], origin, size, angle)
    touches_guard = placed[mask.triangles].any(axis=1)
    for _ in range(8):
        vertices[placed] = guard
        if (signed_areas(vertices, mask.triangles[touches_guard]) > 0).all():
            break
        # A face far from the generic shape can cross the ring: widen it.
        guard = centre + (guard - centre) * 1.12
    _unfold(vertices, mask)
    return _fitted(vertices, mask, image_size, origin, size, angle, "landmarks")


def _unfold(vertices: np.ndarray, mask: TalkMask, rounds: int = 40) -> None:
    """Relax face vertices of folded skin triangles toward their neighbours, in place.

    Landmarks on a drawing with a side glance or odd proportions can put a jaw
    or brow vertex across its neighbour; a folded triangle would show its
    texture twice. Each round moves the vertices of the folded triangles half
    way to the mean of their mesh neighbours (a local Laplacian smoothing),
    which untangles small folds and leaves good parts of the mesh alone.
    Eye and mouth interiors, which are thin by design, are not checked.
    """
    triangles = mask.triangles
    face = mask.roles == "face"
    interior = np.zeros(len(mask.vertices), bool)
    for name in ("inner_lip_upper", "inner_lip_lower", "right_eye_upper", "right_eye_lower", "left_eye_upper",
                 "left_eye_lower"):
        interior[list(mask.groups.get(name, ()))] = True
    # Skin triangles: those not made only of inner-lip or eyelid vertices.
    skin = ~interior[triangles].all(axis=1)
    neighbours: list[set[int]] = [set() for _ in range(len(vertices))]
    for a, b, c in triangles.tolist():
        neighbours[a].update((b, c))
        neighbours[b].update((a, c))
        neighbours[c].update((a, b))
    for _ in range(rounds):
        folded = skin & (signed_areas(vertices, triangles) <= 0)
        if not folded.any():
            return
        for i in np.unique(triangles[folded]):
            if face[i]:
                vertices[i] += 0.5 * (vertices[list(neighbours[i])].mean(axis=0) - vertices[i])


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


def expression_to_image(fitted: FittedMask, offsets: np.ndarray) -> np.ndarray:
    """Vertex positions in pixels of the neutral face plus mask-coordinate offsets.

    Parameters
    ----------
    fitted : FittedMask
        The mask fitted to the image.
    offsets : (V, 2) float array
        Offsets in mask coordinates (one unit is the face box's width or height).

    Returns
    -------
    (V, 2) float array
        ``FacialExpression = GenericTalkMask + ExpressionMask``, in image pixels.
    """
    width, height = fitted.image_size_px
    size_px = np.array([fitted.size_norm[0] * width, fitted.size_norm[1] * height])
    return fitted.vertices_px + (offsets * size_px) @ _rotation(fitted.angle_rad).T


def save_fitted_mask(fitted: FittedMask, path: str | os.PathLike[str]) -> None:
    """Write a fitted mask as JSON, atomically (a temporary file, then a rename).

    The format is described by ``imagetalk/data/fitted_mask.schema.json``:
    vertices in pixels of ``image_size`` (written with every digit, so a
    mask read back on the same image is exactly the one saved), and the face
    box's base and size in normalized image coordinates (paper Figure 2).
    """
    width, height = fitted.image_size_px
    payload = {
        "format": _FITTED_FORMAT,
        "version": _FITTED_VERSION,
        "image_size": [int(width), int(height)],
        "base": [float(v) for v in fitted.base_norm],
        "size": [float(v) for v in fitted.size_norm],
        "angle": float(fitted.angle_rad),
        "source": fitted.source,
        "vertices": np.asarray(fitted.vertices_px, dtype=np.float64).tolist(),
    }
    with atomic_path(path) as temp:
        temp.write_text(json.dumps(payload, indent=None, allow_nan=False) + "\n", encoding="utf-8")


def _floats(value: object, field: str, name: str, again: str) -> np.ndarray:
    """A field's numbers as floats; MaskFileError for an integer beyond the float range (JSON allows any)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except OverflowError:
        raise MaskFileError(f"mask file {name!r} has a number too large to be a coordinate (field {field!r}); "
                            f"{again}") from None


def _folds(vertices: np.ndarray, mask: TalkMask, width: int, height: int) -> bool:
    """Whether any triangle is folded over (by more than rounding) or has an area that is not finite."""
    with np.errstate(all="ignore"):  # absurd coordinates overflow here; they count as folds
        areas = signed_areas(vertices, mask.triangles)
    return bool(not np.isfinite(areas).all() or (areas < -1e-6 * width * height).any())


def _pixels(count: int) -> str:
    """An image side for a message; a side of hundreds of digits is not printed in full."""
    digits = str(count)
    return digits if len(digits) <= 9 else f"{digits[:3]}...({len(digits)} digits)"


def load_fitted_mask(path: str | os.PathLike[str], mask: TalkMask, image_size: tuple[int, int]) -> FittedMask:
    """Read a mask written by :func:`save_fitted_mask` and place it on an image of ``image_size``.

    The file is checked against ``fitted_mask.schema.json``. A mask saved for
    the same image at another resolution is scaled to ``image_size``. Face
    vertices outside the image are moved to its edge, with a warning.

    Raises
    ------
    MaskFileError
        If the file is missing, not JSON, of another format or version, or a
        field is missing or malformed (the message names the field), or its
        vertices do not match the Talk Mask or fold triangles.
    """
    name = str(path)
    again = "fit the face again with 'imagetalk fit'"
    raw = read_json(path, MaskFileError, "mask file", "make one with 'imagetalk fit IMAGE -o MASK.json'", again)
    if not isinstance(raw, dict) or raw.get("format") != _FITTED_FORMAT:
        raise MaskFileError(f"{name!r} is not an Image Talk mask file (field 'format'); make one with "
                            "'imagetalk fit'")
    if raw.get("version") != _FITTED_VERSION:
        raise MaskFileError(f"mask file {name!r} has version {raw.get('version')!r} (field 'version'), this "
                            f"Image Talk reads version {_FITTED_VERSION}; {again}")
    problems = list(schema_errors(raw, load_schema(_FITTED_SCHEMA)))
    if problems:
        field_name, problem = problems[0]
        more = f" (and {len(problems) - 1} more problems)" if len(problems) > 1 else ""
        raise MaskFileError(f"mask file {name!r} lacks or mangles the field {field_name!r}: it {problem}{more}; "
                            f"{again}")
    vertices = _floats(raw["vertices"], "vertices", name, again)
    if vertices.shape != mask.vertices.shape:
        raise MaskFileError(f"mask file {name!r} has {len(vertices)} vertices (field 'vertices'), the Talk Mask "
                            f"has {len(mask.vertices)}; {again}")
    base = tuple(float(v) for v in _floats(raw["base"], "base", name, again))
    size = tuple(float(v) for v in _floats(raw["size"], "size", name, again))
    angle = float(_floats(raw.get("angle", 0.0), "angle", name, again))
    if not (np.isfinite(vertices).all() and all(map(math.isfinite, (*base, *size, angle)))):
        raise MaskFileError(f"mask file {name!r} has coordinates that are not finite numbers (field 'vertices', "
                            f"'base', 'size' or 'angle'); {again}")
    width, height = (int(v) for v in image_size)
    saved_width, saved_height = (int(v) for v in raw["image_size"])
    if (saved_width, saved_height) != (width, height):
        # Aspect ratios more than 2 % apart, in exact integers: a saved side may be too large for a float.
        if 50 * abs(saved_width * height - width * saved_height) > width * saved_height:
            raise MaskFileError(f"mask file {name!r} was fitted to a {_pixels(saved_width)}x{_pixels(saved_height)} "
                                f"image, not this {width}x{height} one (field 'image_size'); {again}")
        # Same picture at another resolution: the mask is stored relative to its own image.
        with np.errstate(over="ignore"):  # a coordinate near 1e308 overflows: refused just below
            vertices = vertices * [width / saved_width, height / saved_height]
        if not np.isfinite(vertices).all():
            raise MaskFileError(f"mask file {name!r} has coordinates too large to scale to this {width}x{height} "
                                f"image (field 'vertices'); {again}")
    if _folds(vertices, mask, width, height):
        raise MaskFileError(f"mask file {name!r} folds triangles over each other (field 'vertices'); move the "
                            f"crossed vertices back or {again}")
    # Moving a face vertex that lies far outside the image to its edge can fold its triangles as well.
    face = mask.roles == "face"
    if _folds(np.where(face[:, None], np.clip(vertices, 0.0, [width - 1, height - 1]), vertices), mask, width,
              height):
        raise MaskFileError(f"mask file {name!r} has face vertices outside the {width}x{height} image, and moving "
                            f"them to its edge folds triangles (field 'vertices'); move them into the image or "
                            f"{again}")
    vertices = _clamp_face(vertices, face, (width, height), f"mask file {name!r}")
    return FittedMask(vertices_px=vertices, triangles=mask.triangles, image_size_px=(width, height),
                      base_norm=(base[0], base[1]), size_norm=(size[0], size[1]), angle_rad=angle,
                      source="file")
