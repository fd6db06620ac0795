"""The pipeline's mask-editing functions the web app's editors stand on (no server here)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.face.edit import drag_fitted, fitted_box, move_box
from imagetalk.face.mask import expression_to_image, image_to_expression, load_talk_mask

MASK = load_talk_mask()


@pytest.fixture(scope="module")
def face(astronaut) -> pipeline.Face:
    return pipeline.fit_face(astronaut)


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.2, np.pi])
def test_expression_from_vertices_inverts_expression_to_image(face, angle):
    rolled = pipeline.Face(face.image, dataclasses.replace(face.mask, angle_rad=angle, size_norm=(0.41, 0.57)))
    rng = np.random.default_rng(3)
    offsets = rng.normal(0.0, 0.05, (len(MASK.vertices), 2))
    pixels = expression_to_image(rolled.mask, offsets)
    assert np.abs(pipeline.expression_from_vertices(rolled, pixels) - offsets).max() < 1e-9
    back = expression_to_image(rolled.mask, image_to_expression(rolled.mask, pixels))
    assert np.abs(back - pixels).max() < 1e-9
    assert not pipeline.expression_from_vertices(rolled, rolled.mask.vertices_px).any(), "neutral is zero, exactly"


def test_box_drag_and_folds_are_those_of_the_editing_stage(face):
    assert pipeline.box_of(face) == fitted_box(face.mask)
    box = (100.0, 60.0, 200.0, 260.0)
    moved = pipeline.move_mask_box(face, box)
    assert moved.image is face.image and np.array_equal(moved.mask.vertices_px, move_box(face.mask, box).vertices_px)
    corner = MASK.groups["mouth_corners"][0]
    target = tuple(face.mask.vertices_px[corner] + [-6.0, 4.0])
    for force in (True, False):
        dragged = pipeline.drag_mask(face, corner, target, force)
        assert np.array_equal(dragged.mask.vertices_px,
                              drag_fitted(face.mask, MASK, corner, target, force).vertices_px)
    assert not pipeline.mask_folds(face).any()
    # Pulling the mouth corner across the face turns triangles over.
    far = tuple(face.mask.vertices_px[MASK.groups["mouth_corners"][1]] + [40.0, 0.0])
    folded = pipeline.mask_folds(pipeline.drag_mask(face, corner, far, force=False))
    assert folded.shape == (len(MASK.triangles),) and folded.any()
