"""Automatic fitting of the Talk Mask to one image, from the face's landmarks (paper §5.2).

Every face vertex of the mask follows its mediapipe landmark; the guard ring
round the head is placed from the generic mask through the face's box and
roll. Landmark models err in ways that would fold the mesh (crossed lips and
lids, a jaw vertex across its neighbour); the fit untangles them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from imagetalk.errors import SettingsError
from imagetalk.face.geometry import _fitted, _frame, _mask_to_image, _rotation, depth_px, signed_areas
from imagetalk.face.search import DETECT_MAX_SIDE, MIN_IMAGE_SIDE, list_faces
from imagetalk.types import FaceLandmarks, FittedMask, TalkMask

__all__ = ["locate_face", "fit_image", "fit_to_landmarks", "MIN_IMAGE_SIDE", "DETECT_MAX_SIDE"]


# Upper and lower inner-lip landmarks that face each other, left to right;
# a closed mouth may put them in the wrong order by a fraction of a pixel.
_INNER_LIP_PAIRS = ((191, 95), (80, 88), (81, 178), (82, 87), (13, 14), (312, 317), (311, 402),
                    (310, 318), (415, 324))
#: A mouth whose inner lips are less than this fraction of its width apart counts as closed.
_CLOSED_MOUTH_GAP = 0.12
#: The face's own depth is used only when the generic head shape (scaled, and tilted as the face is turned)
#: explains this share of its variance: below it the landmark model is guessing.
_OWN_DEPTH_MIN_R2 = 0.6
#: A landmark whose own depth lies farther than this share of the face's width from that fit is an error
#: of the model's, and takes the fit's depth instead.
_OWN_DEPTH_OUTLIER = 0.2
#: ... and when more than a tenth of them are such errors, none is trusted.
_OWN_DEPTH_INLIERS = 0.9
_EYELID_PAIRS = ((246, 7), (161, 144), (159, 145), (157, 153), (173, 155),
                 (466, 249), (388, 373), (386, 374), (384, 380), (398, 382))


def locate_face(image: np.ndarray, face_index: int = 0, name: str = "the image",
                faces: tuple[FaceLandmarks, ...] | None = None) -> FaceLandmarks:
    """Face landmarks of one face of :func:`~imagetalk.face.search.list_faces`, small faces in big photos included.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        RGB (grey and RGBA are accepted, as by ``find_faces``).
    face_index : int
        Which face, in ``list_faces``' order: largest box first, equal areas left to right.
    name : str
        How to call the image in error messages.
    faces : tuple of FaceLandmarks, optional
        ``list_faces(image)`` if the caller has it already (then it is not searched again).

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
    faces = list_faces(image, name) if faces is None else faces
    if not 0 <= face_index < len(faces):
        raise SettingsError(f"--face {face_index} asked for, but only {len(faces)} face(s) found in {name!r}; "
                            f"use 0 to {len(faces) - 1} (see 'imagetalk faces IMAGE')")
    return faces[face_index]


def fit_image(mask: TalkMask, image: np.ndarray, face_index: int = 0, name: str = "the image",
              faces: tuple[FaceLandmarks, ...] | None = None) -> FittedMask:
    """Automatic fitting: find the face's landmarks and fit the mask to them.

    Parameters
    ----------
    mask : TalkMask
    image : (H, W, 3) uint8 array
    face_index : int
        Which face, largest first.
    name : str
        How to call the image in error messages.
    faces : tuple of FaceLandmarks, optional
        As for :func:`locate_face`.

    Returns
    -------
    FittedMask

    Raises
    ------
    ImageInputError, FaceNotFoundError, SettingsError
        As :func:`locate_face`.
    """
    landmarks = locate_face(image, face_index, name, faces)
    return fit_to_landmarks(mask, landmarks, (image.shape[1], image.shape[0]))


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
    fitted = _fitted(vertices, mask, image_size, origin, size, angle, "landmarks")
    return dataclasses.replace(fitted, depth_px=_own_depth(fitted, mask, landmarks))


def _own_depth(fitted: FittedMask, mask: TalkMask, landmarks: FaceLandmarks) -> np.ndarray | None:
    """Each vertex's depth from the face's own landmarks (pixels, 0 at the nose tip, larger farther), or
    None where the landmark model is unsure of it.

    The generic head shape, scaled in depth and tilted in x and y (a photo of a face turned aside has
    its depth tilted so), is fitted to the landmarks' depth by least squares. When it explains less
    than :data:`_OWN_DEPTH_MIN_R2` of the variance, the model's depth is noise and the generic shape
    is used. Single landmarks farther than :data:`_OWN_DEPTH_OUTLIER` face widths from the fit (refitted
    without them) take the fit's value; with more than a tenth of them so, none is trusted. The guard
    ring keeps the generic depth: it does not move with the head.
    """
    if landmarks.depth_px is None or mask.depth is None:
        return None
    face = mask.landmark_ids >= 0
    own = landmarks.depth_px[mask.landmark_ids[face]] - landmarks.depth_px[1]  # landmark 1 is the nose tip
    generic = depth_px(fitted, mask)
    xy = fitted.vertices_px[face]
    width = float(np.ptp(xy[:, 0])) or 1.0
    design = np.column_stack([generic[face], np.ones(len(xy)), (xy - xy.mean(axis=0)) / width])
    if not np.isfinite(own).all():
        return None
    inliers = np.ones(len(own), bool)
    for _ in range(3):  # refitted without the outliers, so one wild landmark cannot spoil the rest
        coefficients, *_ = np.linalg.lstsq(design[inliers], own[inliers], rcond=None)
        fit = design @ coefficients
        inliers = np.abs(own - fit) <= _OWN_DEPTH_OUTLIER * width
    spread = float(np.var(own[inliers])) if inliers.mean() >= _OWN_DEPTH_INLIERS else 0.0
    if not (spread > 0 and coefficients[0] > 0
            and 1.0 - float(np.var((own - fit)[inliers])) / spread >= _OWN_DEPTH_MIN_R2):
        return None
    depth = generic.copy()
    depth[face] = np.where(inliers, own, fit)
    return depth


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
