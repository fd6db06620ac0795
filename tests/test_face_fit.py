"""Fitting the Talk Mask: automatic, by box, by four points, by hand; mask files; the expression pool."""

from __future__ import annotations

import itertools
import json
import logging

import cv2
import numpy as np
import pytest

from imagetalk.errors import FaceNotFoundError, ImageInputError, MaskFileError, SettingsError
from imagetalk.face.landmarks import find_faces
from imagetalk.face.mask import (
    drag_fitted,
    drag_with_force,
    expression_to_image,
    fit_image,
    fit_to_box,
    fit_to_points,
    fitted_box,
    load_expression_classes,
    load_expressions,
    load_fitted_mask,
    load_talk_mask,
    locate_face,
    move_box,
    move_vertex,
    parse_points,
    save_fitted_mask,
    signed_areas,
)

MASK = load_talk_mask()
POOL = load_expressions()
CLASSES = load_expression_classes()
MOUTHS = CLASSES["mouth"]
EMOTIONS = CLASSES["emotion"]
FACE = MASK.roles == "face"
RAW = json.loads((__import__("importlib.resources").resources.files("imagetalk") / "data" / "talk_mask.json")
                 .read_text(encoding="utf-8"))
INTERIOR = np.zeros(len(MASK.triangles), bool)
INTERIOR[RAW["triangle_groups"]["mouth_interior"] + RAW["triangle_groups"]["eye_interior"]] = True
INDEX = {int(lm): i for i, lm in enumerate(MASK.landmark_ids) if lm >= 0}
DRAWINGS = ["cm1.png", "einstein_01.png", "man_face_darek_adamkiewi_01.png", "head1.png", "head11.png"]


def _features(points: np.ndarray, by_landmark: bool) -> np.ndarray:
    """Right eye centre, left eye centre, right and left mouth corner."""
    pick = (lambda i: points[i]) if by_landmark else (lambda i: points[INDEX[i]])
    return np.array([(pick(33) + pick(133)) / 2, (pick(263) + pick(362)) / 2, pick(61), pick(291)])


def _no_folds(vertices: np.ndarray) -> bool:
    areas = signed_areas(vertices, MASK.triangles)
    return bool((areas[~INTERIOR] > 0).all() and (areas[INTERIOR] > -1e-4).all())


# --------------------------------------------------------------------------- drag-with-force (Figure 7)

BOX = (10.0, 20.0, 100.0, 80.0)  # O = (10, 20), P = (110, 20), R = (10, 100), Q = (110, 100)
CORNERS = np.array([[10, 20], [110, 20], [10, 100], [110, 100]], float)


def _points():
    rng = np.random.default_rng(4)
    inner = rng.uniform([10, 20], [110, 100], size=(30, 2))
    edges = np.array([[10, 50], [110, 70], [60, 20], [40, 100]], float)
    return np.vstack([CORNERS, edges, [[50.0, 60.0]], inner])


def test_dragged_vertex_lands_and_corners_and_edges_stay():
    v = _points()
    t = 8
    moved = drag_with_force(v, BOX, t, (70.0, 45.0))
    assert moved[t] == pytest.approx([70.0, 45.0])
    assert np.array_equal(moved[:4], CORNERS)
    assert moved[4, 0] == 10 and moved[5, 0] == 110 and moved[6, 1] == 20 and moved[7, 1] == 100
    assert np.array_equal(v, _points())  # pure: the input is not touched


@pytest.mark.parametrize(("point", "corner"), [((30, 30), (10, 20)),   # upper left: O
                                                 ((30, 90), (10, 100)),  # lower left: R
                                                 ((90, 30), (110, 20)),  # upper right: P
                                                 ((90, 90), (110, 100))])  # lower right: Q
def test_each_quadrant_keeps_its_ratio_to_its_corner(point, corner):
    v = np.array([[50.0, 60.0], point])
    moved = drag_with_force(v, BOX, 0, (65.0, 50.0))
    corner = np.array(corner, float)
    # OA : OT is kept, per axis, for the corner of A's quadrant.
    ratio_old = (v[1] - corner) / (v[0] - corner)
    ratio_new = (moved[1] - corner) / (moved[0] - corner)
    assert ratio_new == pytest.approx(ratio_old)


def test_drag_keeps_order_and_clips_to_the_box():
    v = _points()
    moved = drag_with_force(v, BOX, 8, (500.0, -40.0))
    assert moved[8] == pytest.approx([110.0, 20.0])
    inside = (moved >= [10, 20]).all() and (moved <= [110, 100]).all()
    assert inside


def test_drag_leaves_fixed_and_outside_vertices():
    v = np.vstack([_points(), [[0.0, 0.0], [200.0, 50.0]]])
    movable = np.ones(len(v), bool)
    movable[9] = False
    moved = drag_with_force(v, BOX, 8, (70.0, 45.0), movable=movable)
    assert np.array_equal(moved[9], v[9])
    assert np.array_equal(moved[-2:], v[-2:])
    assert not np.array_equal(moved[10], v[10])


def test_move_vertex_moves_one_only():
    v = _points()
    moved = move_vertex(v, 3, (1.0, 2.0))
    assert moved[3].tolist() == [1.0, 2.0]
    assert np.array_equal(np.delete(moved, 3, 0), np.delete(v, 3, 0))


@pytest.fixture(scope="module")
def astronaut_landmarks(astronaut):
    return find_faces(astronaut)[0]


@pytest.fixture(scope="module")
def astronaut_fit(astronaut):
    return fit_image(MASK, astronaut)


def test_drag_on_a_fitted_face_keeps_guards_and_does_not_fold(astronaut_fit):
    corner = INDEX[61]
    target = astronaut_fit.vertices_px[corner] + [-3.0, -4.0]
    dragged = drag_fitted(astronaut_fit, MASK, corner, target)
    assert np.allclose(dragged.vertices_px[corner], target)
    assert np.array_equal(dragged.vertices_px[~FACE], astronaut_fit.vertices_px[~FACE])
    assert _no_folds(dragged.vertices_px)
    with pytest.raises(ValueError, match="guard"):
        drag_fitted(astronaut_fit, MASK, int(np.flatnonzero(~FACE)[0]), (0, 0))


def test_move_box_keeps_local_edits(astronaut_fit):
    edited = drag_fitted(astronaut_fit, MASK, INDEX[61], astronaut_fit.vertices_px[INDEX[61]] + [-2, 0],
                         force=False)
    x, y, w, h = fitted_box(edited)
    moved = move_box(edited, (x + 20, y - 10, w * 1.2, h * 0.9))
    assert fitted_box(moved) == pytest.approx((x + 20, y - 10, w * 1.2, h * 0.9))
    back = move_box(moved, (x, y, w, h))
    assert np.allclose(back.vertices_px, edited.vertices_px, atol=1e-9)
    assert _no_folds(moved.vertices_px)


def test_move_box_of_a_box_fit_is_a_box_fit():
    fit = fit_to_box(MASK, (100, 50, 200, 260), (400, 400))
    moved = move_box(fit, (50, 60, 100, 130))
    assert np.allclose(moved.vertices_px, fit_to_box(MASK, (50, 60, 100, 130), (400, 400)).vertices_px)


# --------------------------------------------------------------------------- automatic fitting


def test_automatic_fit_lands_on_the_detectors_landmarks(astronaut, astronaut_fit, astronaut_landmarks):
    eyes = _features(astronaut_landmarks.points_px, True)
    iod = np.linalg.norm(eyes[1] - eyes[0])
    fitted = _features(astronaut_fit.vertices_px, False)
    assert (np.linalg.norm(fitted - eyes, axis=1) < 0.05 * iod).all()
    assert _no_folds(astronaut_fit.vertices_px)


@pytest.fixture(scope="module")
def grace_hopper():
    cbook = pytest.importorskip("matplotlib.cbook")
    with cbook.get_sample_data("grace_hopper.jpg") as handle:
        data = np.frombuffer(handle.read(), np.uint8)
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def test_grace_hopper_fits(grace_hopper):
    fit = fit_image(MASK, grace_hopper)
    (face,) = find_faces(grace_hopper)
    truth = _features(face.points_px, True)
    iod = np.linalg.norm(truth[1] - truth[0])
    assert (np.linalg.norm(_features(fit.vertices_px, False) - truth, axis=1) < 0.05 * iod).all()
    assert _no_folds(fit.vertices_px)


def test_most_drawings_fit_automatically(shared_faces):
    from imagetalk.media.image import load_image

    fitted = 0
    for name in DRAWINGS:
        image = load_image(shared_faces / name)
        try:
            fit = fit_image(MASK, image)
        except FaceNotFoundError:
            continue
        fitted += _no_folds(fit.vertices_px)
    assert fitted >= 4


def test_tiny_image_is_refused():
    with pytest.raises(ImageInputError, match="64"):
        locate_face(np.zeros((40, 300, 3), np.uint8))
    with pytest.raises(ImageInputError):
        fit_to_box(MASK, (0, 0, 10, 10), (50, 50))


def test_no_face_and_bad_face_index(astronaut):
    with pytest.raises(FaceNotFoundError, match="--points"):
        locate_face(np.full((200, 200, 3), 255, np.uint8))
    with pytest.raises(SettingsError, match="--face 3"):
        locate_face(astronaut, face_index=3)


def test_huge_image_is_fitted_on_a_small_copy(astronaut, astronaut_landmarks):
    canvas = np.full((4000, 8000, 3), 128, np.uint8)
    canvas[:, 2000:6000] = cv2.resize(astronaut, (4000, 4000), interpolation=cv2.INTER_LINEAR)
    face = locate_face(canvas)
    expected = astronaut_landmarks.points_px * (4000 / 512) + [2000, 0]
    iod = np.linalg.norm(expected[263] - expected[33])
    assert np.median(np.linalg.norm(face.points_px - expected, axis=1)) < 0.05 * iod


def test_exif_orientation_is_honoured(tmp_path, astronaut):
    image_mod = pytest.importorskip("PIL.Image")
    from imagetalk.media.image import load_image

    picture = image_mod.fromarray(np.ascontiguousarray(np.rot90(astronaut[:, :400])))  # lying on its side
    exif = image_mod.Exif()
    exif[0x0112] = 6  # "rotate 90 clockwise to display"
    path = tmp_path / "rotated.jpg"
    picture.save(path, exif=exif.tobytes(), quality=95)
    loaded = load_image(path)
    assert loaded.shape[:2] == (512, 400)
    fit = fit_image(MASK, loaded)
    assert abs(fit.angle_rad) < 0.2


# --------------------------------------------------------------------------- four points


def test_points_fit_puts_the_features_on_the_points(astronaut_landmarks):
    truth = _features(astronaut_landmarks.points_px, True)
    fit = fit_to_points(MASK, *truth, (512, 512))
    assert fit.source == "points"
    iod = np.linalg.norm(truth[1] - truth[0])
    assert (np.linalg.norm(_features(fit.vertices_px, False) - truth, axis=1) < 0.05 * iod).all()
    assert _no_folds(fit.vertices_px)
    assert abs(fit.angle_rad) < 0.2


def test_points_fit_refuses_mirrored_or_collinear_points():
    with pytest.raises(SettingsError, match="mirrored"):
        fit_to_points(MASK, (200, 100), (100, 100), (190, 200), (110, 200), (300, 300))
    with pytest.raises(SettingsError, match="one line"):
        fit_to_points(MASK, (100, 100), (150, 100), (200, 100), (250, 100), (300, 300))


def test_parse_points():
    assert parse_points("1,2;3,4;5,6;7.5,8") == ((1, 2), (3, 4), (5, 6), (7.5, 8))
    for bad, message in (("1,2;3,4;5,6", "got 3"), ("1,2;3,4;5,6;x,8", "left mouth corner"),
                         ("1,2;3;5,6;7,8", "left eye"), ("1,2;3,4;5,6;nan,8", "finite")):
        with pytest.raises(SettingsError, match=message):
            parse_points(bad)


def test_a_drawing_fitted_by_points_talks(shared_faces):
    from imagetalk.media.image import load_image
    from imagetalk.render.warp import MeshWarper

    image = load_image(shared_faces / "head11.png")
    height, width = image.shape[:2]
    truth = _features(find_faces(image)[0].points_px, True)
    fit = fit_to_points(MASK, *truth, (width, height))
    opened = expression_to_image(fit, POOL.offsets["open"])
    assert _no_folds(opened)
    frame = MeshWarper(image, fit.vertices_px, fit.triangles).warp(opened)
    assert np.abs(frame.astype(int) - image).max() > 50


# --------------------------------------------------------------------------- mask files


def test_mask_file_round_trips_exactly(tmp_path, astronaut_fit):
    path = tmp_path / "face.mask.json"
    save_fitted_mask(astronaut_fit, path)
    loaded = load_fitted_mask(path, MASK, (512, 512))
    assert np.array_equal(loaded.vertices_px, astronaut_fit.vertices_px)
    assert loaded.base_norm == astronaut_fit.base_norm and loaded.size_norm == astronaut_fit.size_norm
    assert loaded.angle_rad == astronaut_fit.angle_rad
    again = tmp_path / "again.json"
    save_fitted_mask(loaded, again)
    assert json.loads(again.read_text())["vertices"] == json.loads(path.read_text())["vertices"]


def test_schema_names_the_required_fields():
    from imagetalk.face.schema import load_schema

    schema = load_schema("fitted_mask.schema.json")
    assert set(schema["required"]) == {"format", "version", "image_size", "base", "size", "vertices"}


def test_face_vertices_outside_the_image_are_clamped(tmp_path, astronaut_fit, caplog):
    path = tmp_path / "m.json"
    save_fitted_mask(astronaut_fit, path)
    raw = json.loads(path.read_text())
    chin = INDEX[152]
    raw["vertices"] = [[x, y + 350.0] for x, y in raw["vertices"]]  # the whole mask slid down, chin off the image
    path.write_text(json.dumps(raw))
    with caplog.at_level(logging.WARNING):
        loaded = load_fitted_mask(path, MASK, (512, 512))
    assert loaded.vertices_px[chin, 1] == 511
    assert "outside" in caplog.text
    guards = astronaut_fit.vertices_px[~FACE] + [0, 350]
    assert (loaded.vertices_px[~FACE] == guards).all()  # guards may stay outside
    with caplog.at_level(logging.WARNING):
        fit_to_box(MASK, (100, 300, 200, 260), (400, 400))
    assert "box fit" in caplog.text


def test_wrong_field_types_are_named(tmp_path, astronaut_fit):
    path = tmp_path / "m.json"
    save_fitted_mask(astronaut_fit, path)
    raw = json.loads(path.read_text())
    raw["angle"] = "flat"
    path.write_text(json.dumps(raw))
    with pytest.raises(MaskFileError, match="'angle'"):
        load_fitted_mask(path, MASK, (512, 512))


# --------------------------------------------------------------------------- the expression pool


def test_pool_has_the_papers_expressions_and_classes():
    for name in (*MOUTHS, "blink", "happy", "sad", "anger", "horror", "surprise", "semi_neutral"):
        assert POOL.offsets[name].shape == MASK.vertices.shape, name
    for labels in CLASSES.values():
        assert set(labels) <= set(POOL.names)
    assert CLASSES["a"] == ("open",) and CLASSES["i"] == ("spread",) and CLASSES["u"] == ("round_close",)
    # Only face vertices ever move: the guard ring keeps the background still.
    for name, offsets in POOL.offsets.items():
        assert not offsets[~FACE].any(), name


def test_semi_neutral_is_slightly_open():
    upper, lower = MASK.groups["inner_lip_upper"], MASK.groups["inner_lip_lower"]
    middle = len(upper) // 2

    def gap(name):
        v = MASK.vertices + POOL.offsets[name]
        return v[lower[middle], 1] - v[upper[middle], 1]

    assert 0 < gap("semi_neutral") < gap("teeth") < gap("open")


def test_emotions_move_brows_and_mouth_corners_the_right_way():
    brows = list(MASK.groups["brows"])
    corners = list(MASK.groups["mouth_corners"])
    dy = {name: (POOL.offsets[name][brows, 1].mean(), POOL.offsets[name][corners, 1].mean()) for name in EMOTIONS}
    assert dy["happy"][1] < 0 < dy["sad"][1]  # y is down: happy corners rise, sad ones fall
    assert dy["surprise"][0] < 0 and dy["horror"][0] < 0 < dy["anger"][0]


@pytest.mark.parametrize("emotion", EMOTIONS)
def test_every_emotion_mixes_with_every_mouth_and_the_blink(emotion):
    for mouth, blink in itertools.product(MOUTHS, (0.0, 0.5, 1.0)):
        for weight in (0.5, 1.0):
            offsets = weight * POOL.offsets[emotion] + POOL.offsets[mouth] + blink * POOL.offsets["blink"]
            assert _no_folds(MASK.vertices + offsets), (emotion, weight, mouth, blink)


def test_emotion_mixes_do_not_fold_the_skin_of_a_real_face(astronaut_fit):
    # On a real face the lids are not the generic ones, so a full blink may turn the thin
    # eye-interior triangles over by a fraction of a pixel; the skin must never fold.
    for a, b in itertools.combinations_with_replacement(EMOTIONS, 2):
        for mouth in MOUTHS:
            offsets = 0.5 * POOL.offsets[a] + 0.5 * POOL.offsets[b] + POOL.offsets[mouth] + POOL.offsets["blink"]
            areas = signed_areas(expression_to_image(astronaut_fit, offsets), MASK.triangles)
            assert (areas[~INTERIOR] > 0).all(), (a, b, mouth)
