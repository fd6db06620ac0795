"""Tests of FaceRenderer: static pixels untouched, no holes, mouth interior, eyelids."""

from __future__ import annotations

import numpy as np
import pytest

from imagetalk.animate.pose import blend_offsets
from imagetalk.face.mask import expression_to_image, load_expressions, load_talk_mask
from imagetalk.render.face import FaceRenderer


@pytest.fixture(scope="module")
def setup(astronaut):
    from imagetalk.pipeline import fit_face

    face = fit_face(astronaut, "astronaut")
    g = load_talk_mask().groups
    renderer = FaceRenderer(
        face.image, face.mask.vertices_px, face.mask.triangles,
        inner_lip_upper=g["inner_lip_upper"], inner_lip_lower=g["inner_lip_lower"],
        outer_lip_upper=g["outer_lip_upper"], outer_lip_lower=g["outer_lip_lower"],
        eyes=[(g["right_eye_upper"], g["right_eye_lower"]), (g["left_eye_upper"], g["left_eye_lower"])])
    pool = load_expressions()

    def pose(**weights):
        return expression_to_image(face.mask, blend_offsets(pool, weights))

    return face, g, renderer, pose


def test_static_pixels_bit_identical(setup):
    face, _, r, pose = setup
    frame = r.render(pose(open=1.0, blink=0.5))
    x0, y0, x1, y1 = r.last_box
    outside = np.ones(frame.shape[:2], bool)
    outside[y0:y1, x0:x1] = False
    assert np.array_equal(frame[outside], face.image[outside])
    assert np.array_equal(r.render(pose()), face.image)


def test_no_uncovered_pixels_inside_hull(setup):
    face, _, r, pose = setup
    v = pose(open=1.0)
    ids = r._warper.triangle_ids(r.to_output(v))
    import cv2

    hull = cv2.convexHull(np.round(v).astype(np.int32))
    inside = np.zeros(ids.shape, np.uint8)
    cv2.fillConvexPoly(inside, hull, 1)
    inside = cv2.erode(inside, np.ones((3, 3), np.uint8)).astype(bool)
    assert (ids[inside] >= 0).all()


def _mouth_mask(shape, v, g):
    import cv2

    poly = np.concatenate([v[list(g["inner_lip_upper"])], v[list(g["inner_lip_lower"])][-2:0:-1]])
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(poly).astype(np.int32)], 1)
    return cv2.erode(m, np.ones((3, 3), np.uint8)).astype(bool)


def test_mouth_interior_dark_when_open_absent_when_closed(setup):
    face, g, r, pose = setup
    v = pose(open=1.0)
    frame = r.render(v)
    inside = _mouth_mask(frame.shape[:2], v, g)
    assert inside.sum() > 50
    lum = frame[inside].mean(axis=1)
    assert (lum < 60).mean() > 0.15  # a dark cavity between the teeth
    assert (face.image[inside].mean(axis=1) < 60).mean() < 0.05  # not there before
    assert r.opening > 0.1
    closed = pose(closed=1.0)
    frame = r.render(closed)
    assert r.opening == 0.0
    skin = face.image[face.image.shape[0] // 2 - 40, face.image.shape[1] // 2]
    assert (_mouth_mask(frame.shape[:2], closed, g).sum()) < 20 or frame.mean() > 0.5 * skin.mean()


def test_full_blink_covers_the_iris(setup):
    face, g, r, pose = setup
    idx = list(g["right_eye_upper"]) + list(g["right_eye_lower"])
    pts = face.mask.vertices_px[idx]
    x0, y0 = np.floor(pts.min(0)).astype(int)
    x1, y1 = np.ceil(pts.max(0)).astype(int) + 1
    neutral = face.image[y0:y1, x0:x1].mean(axis=2)
    frame = r.render(pose(blink=1.0))
    closed = frame[y0:y1, x0:x1].mean(axis=2)
    dark = neutral < 80  # iris and pupil
    assert dark.sum() > 10
    assert (closed[dark] < 80).mean() < 0.35
    # What covers the eye looks like the lid skin above it.
    lid = face.image[y0 - (y1 - y0):y0, x0:x1].reshape(-1, 3).mean(axis=0)
    assert abs(float(np.median(closed)) - float(lid.mean())) < 60


def test_scaled_output_and_incremental(setup):
    face, _, _, pose = setup
    g = load_talk_mask().groups
    r = FaceRenderer(face.image, face.mask.vertices_px, face.mask.triangles,
                     inner_lip_upper=g["inner_lip_upper"], inner_lip_lower=g["inner_lip_lower"],
                     outer_lip_upper=g["outer_lip_upper"], outer_lip_lower=g["outer_lip_lower"],
                     output_size=(256, 256))
    buf = np.empty((256, 256, 3), np.uint8)
    a = r.render(pose(open=1.0), out=buf).copy()
    r.render(pose(mid=1.0), out=buf, incremental=True)
    b = r.render(pose(open=1.0), out=buf, incremental=True)
    assert np.array_equal(a, b)
    assert a.shape == (256, 256, 3)


def test_the_mesh_overlay_draws_every_edge_at_either_size():
    from imagetalk.render.overlay import draw_mesh

    image = np.full((120, 100, 3), 128, np.uint8)
    vertices = np.array([[10.0, 10.0], [90.0, 10.0], [50.0, 100.0], [50.0, 40.0]])
    triangles = np.array([[0, 1, 3], [1, 2, 3], [2, 0, 3]])
    for supersample, scale in ((False, 1), (True, 2)):
        drawn = draw_mesh(image, vertices, triangles, supersample=supersample)
        assert drawn.shape == (120 * scale, 100 * scale, 3) and np.array_equal(image, np.full_like(image, 128))
        for a, b in ((0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)):  # the middle of each of the 6 edges is green
            x, y = np.round((vertices[a] + vertices[b]) / 2 * scale).astype(int)
            patch = drawn[y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).astype(int)
            assert (patch[:, 1] - patch[:, 0]).max() > 30, (supersample, a, b)
