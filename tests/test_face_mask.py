"""The generic Talk Mask, its expression pool, fitting and mask files."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from imagetalk.errors import MaskFileError
from imagetalk.face.landmarks import find_faces
from imagetalk.face.mask import (
    expression_to_image,
    fit_to_box,
    fit_to_landmarks,
    load_expressions,
    load_fitted_mask,
    load_talk_mask,
    save_fitted_mask,
    signed_areas,
)

MASK = load_talk_mask()
POOL = load_expressions()
RAW = json.loads((__import__("importlib.resources").resources.files("imagetalk") / "data" / "talk_mask.json")
                 .read_text(encoding="utf-8"))
INTERIOR = np.zeros(len(MASK.triangles), bool)
INTERIOR[RAW["triangle_groups"]["mouth_interior"] + RAW["triangle_groups"]["eye_interior"]] = True


def test_mask_size_is_within_the_papers_budget():
    assert len(MASK.vertices) < 200
    assert len(MASK.triangles) < 350
    assert MASK.triangles.min() >= 0 and MASK.triangles.max() < len(MASK.vertices)
    face = MASK.vertices[MASK.roles == "face"]
    assert face.min(axis=0) == pytest.approx([0, 0], abs=1e-6)
    assert face.max(axis=0) == pytest.approx([1, 1], abs=1e-6)


def test_mask_covers_the_facial_features_in_named_groups():
    for group in ("outer_lip_upper", "outer_lip_lower", "inner_lip_upper", "inner_lip_lower", "right_eye_upper",
                  "right_eye_lower", "left_eye_upper", "left_eye_lower", "right_brow", "left_brow", "nose",
                  "face_oval", "forehead", "chin", "guard"):
        assert MASK.groups[group], group
    assert set(MASK.roles) == {"face", "guard"}
    assert (MASK.landmark_ids[MASK.roles == "guard"] == -1).all()
    assert (MASK.landmark_ids[MASK.roles == "face"] >= 0).all()


def test_every_vertex_is_used_and_triangles_are_counter_clockwise():
    assert set(MASK.triangles.ravel()) == set(range(len(MASK.vertices)))
    areas = signed_areas(MASK.vertices, MASK.triangles)
    assert (areas[~INTERIOR] > 0).all()


def poses():
    """Every expression alone, every pair mixed half and half, each with and without a blink."""
    names = [n for n in POOL.names if n != "blink"]
    for a, b in itertools.combinations_with_replacement(names, 2):
        for blink in (0.0, 0.5, 1.0):
            yield f"{a}+{b}+blink{blink}", 0.5 * POOL.offsets[a] + 0.5 * POOL.offsets[b] + blink * POOL.offsets["blink"]
        yield a, POOL.offsets[a]


def test_no_triangle_folds_for_any_expression_or_mix():
    for name, offsets in poses():
        areas = signed_areas(MASK.vertices + offsets, MASK.triangles)
        assert (areas[~INTERIOR] > 0).all(), name
        # The mouth and eye interiors may close to nothing, but never turn inside out.
        assert (areas[INTERIOR] > -1e-4).all(), name


def test_open_mouth_is_open_and_closed_is_closed():
    upper, lower = MASK.groups["inner_lip_upper"], MASK.groups["inner_lip_lower"]
    middle = len(upper) // 2

    def gap(name):
        v = MASK.vertices + POOL.offsets[name]
        return v[lower[middle], 1] - v[upper[middle], 1]

    assert gap("open") > 0.08
    assert gap("closed") == pytest.approx(0.0, abs=1e-6)
    assert gap("open") > gap("mid") > gap("spread") > 0
    corners = MASK.groups["outer_lip_upper"][0], MASK.groups["outer_lip_upper"][-1]

    def width(name):
        v = MASK.vertices + POOL.offsets[name]
        return v[corners[1], 0] - v[corners[0], 0]

    assert width("spread") > width("rest") > width("round") > width("round_close")


@pytest.fixture(scope="module")
def astronaut_fit(astronaut):
    return fit_to_landmarks(MASK, find_faces(astronaut)[0], (512, 512))


def test_fit_records_base_and_size_in_normalized_image_coordinates(astronaut_fit):
    fit = astronaut_fit
    assert fit.source == "landmarks"
    x, y = fit.base_norm
    w, h = fit.size_norm
    # The astronaut's face is in the upper middle of the picture.
    assert 0.25 < x < 0.45 and 0.05 < y < 0.25
    assert 0.12 < w < 0.3 and 0.12 < h < 0.35
    assert abs(fit.angle_rad) < 0.2
    assert (signed_areas(fit.vertices_px, fit.triangles)[~INTERIOR] > 0).all()


def test_expressions_scale_with_the_face(astronaut_fit):
    moved = expression_to_image(astronaut_fit, POOL.offsets["open"]) - astronaut_fit.vertices_px
    chin = MASK.groups["face_oval"][18]
    face_height = astronaut_fit.size_norm[1] * 512
    assert moved[chin, 1] == pytest.approx(0.10 * face_height, rel=0.2)
    still = expression_to_image(astronaut_fit, POOL.offsets["rest"])
    assert np.array_equal(still, astronaut_fit.vertices_px)


def test_box_fit_places_the_generic_mask(tmp_path):
    fit = fit_to_box(MASK, (100, 50, 200, 260), (400, 400))
    face = fit.vertices_px[MASK.roles == "face"]
    assert face.min(axis=0) == pytest.approx([100, 50])
    assert face.max(axis=0) == pytest.approx([300, 310])
    assert fit.base_norm == pytest.approx((0.25, 0.125))
    assert fit.size_norm == pytest.approx((0.5, 0.65))


def test_mask_file_round_trip(tmp_path, astronaut_fit):
    path = tmp_path / "face.mask.json"
    save_fitted_mask(astronaut_fit, path)
    loaded = load_fitted_mask(path, MASK, (512, 512))
    assert np.allclose(loaded.vertices_px, astronaut_fit.vertices_px, atol=1e-3)
    assert loaded.base_norm == pytest.approx(astronaut_fit.base_norm)
    # The same mask on the image at twice the size.
    double = load_fitted_mask(path, MASK, (1024, 1024))
    assert np.allclose(double.vertices_px, astronaut_fit.vertices_px * 2, atol=2e-3)
    assert not list(tmp_path.glob(".*tmp"))


@pytest.mark.parametrize(("content", "message"), [
    ("{not json", "not valid JSON"),
    ('{"format": "something"}', "not an Image Talk mask"),
    ('{"format": "imagetalk.fitted_mask", "version": 99}', "version 99"),
    ('{"format": "imagetalk.fitted_mask", "version": 1}', "version 1"),
    ('{"format": "imagetalk.fitted_mask", "version": 2}', "lacks or mangles the field 'image_size'"),
    ('{"format": "imagetalk.fitted_mask", "version": 2, "image_size": [100, 100], "base": [0, 0], '
     '"size": [1, 1], "vertices": [[0, 0]]}', "has 1 vertices"),
    ('{"format": "imagetalk.fitted_mask", "version": 2, "image_size": [100, 100], "base": [0, 0], '
     '"size": [1, -1], "vertices": [[0, 0]]}', r"field 'size\[1\]'"),
    ('{"format": "imagetalk.fitted_mask", "version": 2, "image_size": [100, 100], "base": [0, 0], '
     '"size": [1, 1], "vertices": [[0, 0], [1, "x"]]}', r"field 'vertices\[1\]\[1\]'"),
])
def test_broken_mask_files_are_named(tmp_path, content, message):
    path = tmp_path / "broken.json"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(MaskFileError, match=message):
        load_fitted_mask(path, MASK, (100, 100))


def test_mask_with_nan_or_folds_is_refused(tmp_path, astronaut_fit):
    path = tmp_path / "m.json"
    save_fitted_mask(astronaut_fit, path)
    raw = json.loads(path.read_text())
    raw["vertices"][3][0] = float("nan")
    path.write_text(json.dumps(raw))  # Python's json writes NaN, as some editors do
    with pytest.raises(MaskFileError, match="not finite"):
        load_fitted_mask(path, MASK, (512, 512))
    raw["vertices"][3][0] = 250.0
    raw["vertices"] = raw["vertices"][::-1]  # scrambled vertex order folds triangles
    path.write_text(json.dumps(raw))
    with pytest.raises(MaskFileError, match="folds"):
        load_fitted_mask(path, MASK, (512, 512))
    with pytest.raises(MaskFileError, match="does not exist"):
        load_fitted_mask(tmp_path / "missing.json", MASK, (512, 512))
