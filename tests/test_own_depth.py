"""The head turns with the face's own depth (issue #18): the landmark model's z on photos, the generic head
shape where the model is unsure, kept in mask files."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.errors import MaskFileError
from imagetalk.face.fit import fit_to_landmarks
from imagetalk.face.geometry import depth_px
from imagetalk.face.mask import load_talk_mask
from imagetalk.face.mask_file import load_fitted_mask, save_fitted_mask
from imagetalk.face.search import list_faces

PHOTOS = Path(__file__).parent / "data" / "photos"
MASK = load_talk_mask()
FACE = MASK.roles == "face"


def _photo(name: str) -> np.ndarray:
    path = PHOTOS / name
    if not path.exists():
        pytest.skip(f"{path} is missing")
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def _generic(fitted) -> np.ndarray:
    return depth_px(dataclasses.replace(fitted, depth_px=None), MASK)


def _tilt(fitted) -> float:
    """How much the depth grows towards the image's right, per face width, beyond the generic shape's."""
    xy = fitted.vertices_px[FACE]
    width = float(np.ptp(xy[:, 0]))
    design = np.column_stack([_generic(fitted)[FACE], np.ones(len(xy)), (xy[:, 0] - xy[:, 0].mean()) / width])
    return float(np.linalg.lstsq(design, fitted.depth_px[FACE], rcond=None)[0][2]) / width


@pytest.mark.parametrize("name", ["open_mouth_obama.jpg", "smile_teeth_biden.jpg", "woman_grid_brbk7n.jpg"])
def test_a_photo_turns_with_its_own_depth_which_is_a_face(name: str) -> None:
    fitted = pipeline.fit_face(_photo(name)).mask
    assert fitted.depth_px is not None and fitted.depth_px.shape == (len(MASK.vertices),)
    own, generic = fitted.depth_px[FACE], _generic(fitted)[FACE]
    # A face's depth: the nose tip nearest, shaped like the generic head, yet not the generic head.
    nose_tip = int(np.flatnonzero(MASK.landmark_ids == 1)[0])
    assert fitted.depth_px[nose_tip] == pytest.approx(0.0, abs=1e-9)
    assert own.min() >= -0.05 * np.ptp(own)
    assert np.corrcoef(own, generic)[0, 1] > 0.8
    assert np.abs(own - generic).max() > 0.03 * np.ptp(generic)
    # The guard ring keeps the generic depth.
    np.testing.assert_array_equal(fitted.depth_px[~FACE], _generic(fitted)[~FACE])


def test_the_depth_of_a_face_turned_aside_is_tilted_the_way_it_turns() -> None:
    """Obama looks a little to the image's right: mirrored, the tilt of his depth changes sign."""
    image = _photo("open_mouth_obama.jpg")
    tilt = _tilt(pipeline.fit_face(image).mask)
    mirrored = _tilt(pipeline.fit_face(np.ascontiguousarray(image[:, ::-1])).mask)
    assert abs(tilt) > 0.1 and abs(mirrored) > 0.1
    assert np.sign(tilt) == -np.sign(mirrored)


def test_depth_the_model_is_unsure_of_falls_back_to_the_generic_head() -> None:
    image = _photo("smile_teeth_biden.jpg")
    landmarks = list_faces(image)[0]
    size = image.shape[1::-1]
    assert fit_to_landmarks(MASK, landmarks, size).depth_px is not None
    noise = np.random.default_rng(3).normal(0, 50.0, len(landmarks.depth_px))
    assert fit_to_landmarks(MASK, dataclasses.replace(landmarks, depth_px=noise), size).depth_px is None
    assert fit_to_landmarks(MASK, dataclasses.replace(landmarks, depth_px=None), size).depth_px is None
    # One landmark wildly wrong is replaced, the rest kept.
    wrong = landmarks.depth_px.copy()
    wrong[4] += 1000.0  # a point on the nose's ridge
    fitted = fit_to_landmarks(MASK, dataclasses.replace(landmarks, depth_px=wrong), size)
    vertex = int(np.flatnonzero(MASK.landmark_ids == 4)[0])
    assert fitted.depth_px is not None and abs(fitted.depth_px[vertex]) < 200.0


def test_a_mask_file_keeps_the_depth_and_refuses_a_broken_one(tmp_path) -> None:
    image = _photo("smile_teeth_biden.jpg")
    fitted = pipeline.fit_face(image).mask
    path = tmp_path / "mask.json"
    save_fitted_mask(fitted, path)
    back = load_fitted_mask(path, MASK, image.shape[1::-1])
    np.testing.assert_array_equal(back.depth_px, fitted.depth_px)
    # The same picture at half the size: the depth halves with it.
    half = load_fitted_mask(path, MASK, (image.shape[1] // 2, image.shape[0] // 2))
    np.testing.assert_allclose(half.depth_px, fitted.depth_px * (image.shape[0] // 2) / image.shape[0])
    raw = json.loads(path.read_text())
    raw["depth"] = raw["depth"][:-1]
    path.write_text(json.dumps(raw))
    with pytest.raises(MaskFileError, match="'depth'"):
        load_fitted_mask(path, MASK, image.shape[1::-1])
    del raw["depth"]
    path.write_text(json.dumps(raw))
    assert load_fitted_mask(path, MASK, image.shape[1::-1]).depth_px is None
