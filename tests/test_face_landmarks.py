"""Face landmarks on real images: a photo, drawings, and geometric invariants.

mediapipe is not installed, so its own output cannot be compared against;
instead the tests check that the landmarks sit on the face and move with the
image when it is mirrored or rotated.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from imagetalk.errors import ImageInputError
from imagetalk.face import landmarks as lm
from imagetalk.face.landmarks import find_faces
from imagetalk.types import FaceLandmarks

skimage_data = pytest.importorskip("skimage.data")

FACES_DIR = Path(__file__).parents[2] / "shared" / "data" / "faces"
DRAWINGS = ["cm1.png", "einstein_01.png", "man_face_darek_adamkiewi_01.png", "head1.png", "head11.png"]

NOSE_TIP, RIGHT_EYE_OUTER, LEFT_EYE_OUTER, LIP_UPPER, LIP_LOWER = 1, 33, 263, 13, 14


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    return skimage_data.astronaut()


@pytest.fixture(scope="module")
def astronaut_face(astronaut) -> FaceLandmarks:
    faces = find_faces(astronaut)
    assert len(faces) == 1
    return faces[0]


def _eye_distance(face: FaceLandmarks) -> float:
    p = face.points_px
    return float(np.linalg.norm(p[LEFT_EYE_OUTER] - p[RIGHT_EYE_OUTER]))


def _assert_plausible(face: FaceLandmarks, shape: tuple[int, ...]) -> None:
    """Landmarks lie on an upright face inside the detector box."""
    p = face.points_px
    assert p.shape == (468, 2) and p.dtype == np.float64
    assert np.isfinite(p).all()
    assert 0.5 <= face.score <= 1.0
    x, y, w, h = face.box_px
    assert w > 0 and h > 0
    nose = p[NOSE_TIP]
    assert x <= nose[0] <= x + w and y <= nose[1] <= y + h
    mouth_y = (p[LIP_UPPER, 1] + p[LIP_LOWER, 1]) / 2
    assert p[RIGHT_EYE_OUTER, 1] < mouth_y and p[LEFT_EYE_OUTER, 1] < mouth_y
    # The subject's right eye is on the image's left in a frontal view.
    assert p[RIGHT_EYE_OUTER, 0] < nose[0] < p[LEFT_EYE_OUTER, 0]
    assert 0.3 * w < _eye_distance(face) < 1.0 * w
    # Nearly all of the mesh is inside the image (a chin may poke out a little).
    hgt, wid = shape[:2]
    inside = (
        (p[:, 0] > -0.05 * wid) & (p[:, 0] < 1.05 * wid) & (p[:, 1] > -0.05 * hgt) & (p[:, 1] < 1.05 * hgt)
    )
    assert inside.mean() > 0.98


# --------------------------------------------------------------------------- photo


def test_astronaut_one_plausible_face(astronaut, astronaut_face):
    face = astronaut_face
    _assert_plausible(face, astronaut.shape)
    x, y, w, h = face.box_px
    # The face is at about x 150-300, y 60-200 of the 512x512 image.
    assert 150 < x + w / 2 < 280 and 80 < y + h / 2 < 180
    assert 60 < w < 160
    assert 40 < _eye_distance(face) < 90
    assert face.score > 0.9


def test_models_loaded_once():
    assert lm.get_models() is lm.get_models()


def test_grey_and_rgba_input(astronaut, astronaut_face):
    grey = cv2.cvtColor(astronaut, cv2.COLOR_RGB2GRAY)
    (face,) = find_faces(grey)
    assert np.median(np.linalg.norm(face.points_px - astronaut_face.points_px, axis=1)) < 3.0

    rgba = np.dstack([astronaut, np.full(astronaut.shape[:2], 255, np.uint8)])
    (face,) = find_faces(rgba)
    np.testing.assert_allclose(face.points_px, astronaut_face.points_px, atol=1e-6)


def test_bad_input_raises():
    with pytest.raises(ImageInputError):
        find_faces(np.zeros((64, 64, 3), np.float32))
    with pytest.raises(ImageInputError):
        find_faces(np.zeros((64, 64, 5), np.uint8))


@pytest.mark.parametrize("kind", ["noise", "white", "black", "gradient"])
def test_no_face(kind):
    rng = np.random.default_rng(1)
    if kind == "noise":
        img = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    elif kind == "white":
        img = np.full((300, 400, 3), 255, np.uint8)
    elif kind == "black":
        img = np.zeros((300, 300), np.uint8)
    else:
        img = np.repeat(np.linspace(0, 255, 500, dtype=np.uint8)[None, :, None], 3, axis=2).repeat(300, 0)
    assert find_faces(img) == ()


def test_two_faces_largest_first(astronaut):
    crop = astronaut[20:260, 100:340]
    small = cv2.resize(crop, None, fx=0.6, fy=0.6, interpolation=cv2.INTER_AREA)
    canvas = np.full((240, 400, 3), 200, np.uint8)
    canvas[:, :240] = crop
    canvas[: small.shape[0], 240 : 240 + small.shape[1]] = small
    faces = find_faces(canvas)
    assert len(faces) == 2
    areas = [f.box_px[2] * f.box_px[3] for f in faces]
    assert areas[0] > areas[1]
    assert faces[0].box_px[0] < 240 <= faces[1].box_px[0]


def test_small_face_in_wide_shot_uses_full_range(astronaut):
    # The face is ~73 px wide in 1280 px: too small for the short-range detector.
    canvas = np.full((720, 1280, 3), 120, np.uint8)
    canvas[300:700, 800:1200] = cv2.resize(astronaut, (400, 400), interpolation=cv2.INTER_AREA)
    assert lm.get_models().detect(canvas) == []
    (face,) = find_faces(canvas)
    nose_expected = np.array([223.0, 131.0]) * 400 / 512 + [800, 300]
    assert np.linalg.norm(face.points_px[NOSE_TIP] - nose_expected) < 8


# --------------------------------------------------------------------------- invariants


def test_mirror_swaps_eyes(astronaut, astronaut_face):
    w = astronaut.shape[1]
    (mirrored,) = find_faces(np.ascontiguousarray(astronaut[:, ::-1]))
    back = mirrored.points_px.copy()
    back[:, 0] = (w - 1) - back[:, 0]
    eye = _eye_distance(astronaut_face)
    p = astronaut_face.points_px
    assert np.linalg.norm(p[RIGHT_EYE_OUTER] - back[LEFT_EYE_OUTER]) < 0.05 * eye
    assert np.linalg.norm(p[LEFT_EYE_OUTER] - back[RIGHT_EYE_OUTER]) < 0.05 * eye
    assert np.linalg.norm(p[NOSE_TIP] - back[NOSE_TIP]) < 0.05 * eye


@pytest.mark.parametrize("angle_deg", [20.0, -20.0])
def test_rotation_moves_points(astronaut, astronaut_face, angle_deg):
    h, w = astronaut.shape[:2]
    rot = cv2.getRotationMatrix2D((w / 2, h / 2), angle_deg, 1.0)
    rotated = cv2.warpAffine(astronaut, rot, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    (face,) = find_faces(rotated)
    expected = astronaut_face.points_px @ rot[:, :2].T + rot[:, 2]
    err = np.linalg.norm(face.points_px - expected, axis=1)
    eye = _eye_distance(astronaut_face)
    assert np.median(err) < 0.03 * eye
    assert err.max() < 0.08 * eye
    # The eye line turns with the image (cv2 angles are counter-clockwise, y down).
    d = face.points_px[LEFT_EYE_OUTER] - face.points_px[RIGHT_EYE_OUTER]
    assert np.degrees(np.arctan2(-d[1], d[0])) == pytest.approx(angle_deg, abs=4.0)


# --------------------------------------------------------------------------- drawings


def _load_drawing(name: str) -> np.ndarray:
    path = FACES_DIR / name
    if not path.is_file():
        pytest.skip(f"{path} is not there")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None
    # OpenCV reads BGR(A); find_faces wants RGB(A).
    if img.ndim == 3 and img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2RGBA)
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


@pytest.mark.parametrize("name", DRAWINGS)
def test_drawing_detected(name):
    img = _load_drawing(name)
    faces = find_faces(img)
    assert len(faces) == 1
    _assert_plausible(faces[0], img.shape)


def test_tight_crop_rescued_by_white_margin():
    img = lm._to_rgb(_load_drawing("einstein_01.png"))
    (face,) = find_faces(img)
    x, y, w, h = (int(v) for v in face.box_px)
    crop = np.ascontiguousarray(img[max(0, y) : y + h, max(0, x) : x + w])
    # Cropped to the box, the drawing has no margin left: the plain image fails ...
    assert lm.get_models().faces(crop) == []
    # ... and the white-margin retry finds it, in the crop's own coordinates.
    (rescued,) = find_faces(crop)
    _assert_plausible(rescued, crop.shape)
    shifted = face.points_px - [max(0, x), max(0, y)]
    assert np.median(np.linalg.norm(rescued.points_px - shifted, axis=1)) < 0.1 * _eye_distance(face)
