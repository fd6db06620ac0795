"""The depth order of the turned head: where moved triangles overlap, the nearer one is drawn (CPU renderer)."""

from __future__ import annotations

import numpy as np
import pytest
from test_head import _photo
from test_render_warp import textured

from imagetalk import pipeline
from imagetalk.animate.head import back_depth, order_depth, turn_in_depth
from imagetalk.render.warp import MeshWarper
from imagetalk.types import HeadKey, MouthKey, Timeline

# Two triangles far apart in the picture, each moved onto the same place: they overlap completely there.
_SOURCE = np.array([[4.0, 4.0], [28.0, 4.0], [4.0, 28.0], [36.0, 36.0], [60.0, 36.0], [36.0, 60.0]])
_TARGET = np.array([[16.0, 16.0], [44.0, 16.0], [16.0, 44.0], [18.0, 18.0], [46.0, 18.0], [18.0, 46.0]])
_OVERLAP = (slice(20, 30), slice(20, 30))


def _warp(order: list[int], depth: np.ndarray | None) -> np.ndarray:
    """The two triangles warped, listed in ``order`` (0 is the first, 1 the second)."""
    triangles = np.array([[0, 1, 2], [3, 4, 5]])[order]
    return MeshWarper(textured(64, 64, seed=3), _SOURCE, triangles).warp(_TARGET, depth=depth)


def _alone(which: int) -> np.ndarray:
    """Only triangle ``which`` moved: its own texture at the overlap."""
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    target = _SOURCE.copy()
    target[3 * which:3 * which + 3] = _TARGET[3 * which:3 * which + 3]
    return MeshWarper(textured(64, 64, seed=3), _SOURCE, triangles[[which]]).warp(target)


@pytest.mark.parametrize("near", [0, 1])
def test_the_nearer_of_two_overlapping_triangles_wins_in_either_list_order(near: int) -> None:
    depth = np.where(np.arange(6) // 3 == near, 10.0, 50.0)  # larger is farther
    expected = _alone(near)[_OVERLAP]
    assert not np.array_equal(expected, _alone(1 - near)[_OVERLAP])  # the two textures differ there
    for order in ([0, 1], [1, 0]):
        assert np.array_equal(_warp(order, depth)[_OVERLAP], expected)
    # Without the depth the later triangle in the list wins: the order would matter.
    later_first = [near, 1 - near]
    assert np.array_equal(_warp(later_first, None)[_OVERLAP], _alone(1 - near)[_OVERLAP])


def test_a_folded_triangle_goes_beneath_even_when_nearer() -> None:
    target = _TARGET.copy()
    target[[4, 5]] = target[[5, 4]]  # the second triangle turned over: it shows its back
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    depth = np.where(np.arange(6) < 3, 50.0, 10.0)  # the folded one is the nearer
    frame = MeshWarper(textured(64, 64, seed=3), _SOURCE, triangles).warp(target, depth=depth)
    assert np.array_equal(frame[_OVERLAP], _alone(0)[_OVERLAP])


def test_a_depth_of_the_wrong_length_is_refused() -> None:
    with pytest.raises(ValueError, match="depth has 5 values"):
        _warp([0, 1], np.zeros(5))


def test_the_guard_ring_lies_behind_the_whole_face_under_any_turn() -> None:
    view = pipeline.FaceView.of(pipeline.fit_face(_photo("open_mouth_obama.jpg")), 256)
    shape, neutral = view.poser.head, view.face.mask.vertices_px
    back, ring = back_depth(neutral, shape), shape.weight == 0
    assert ring.any() and shape.back_px == pytest.approx(back)
    for yaw, pitch in ((0.0, 0.0), (8.0, -4.0), (-14.0, 14.0), (40.0, 30.0)):
        depth = order_depth(neutral, shape, yaw, pitch)
        assert np.allclose(depth[ring], back)
        assert np.allclose(depth[~ring], turn_in_depth(neutral, shape, yaw, pitch)[1][~ring])
        assert depth[~ring].max() <= back + 1e-9


def test_frames_are_bit_identical_with_and_without_the_depth_order_when_nothing_overlaps() -> None:
    """Turns, mouth shapes and jitter overlap no triangle, so the order changes no pixel. A blink's lids and
    some mouth shapes fold a few triangles near their corners for a moment: there the folded ones go
    beneath (measured: 1 to 20 pixels of a 256 px frame, mostly under the painted lid)."""
    from imagetalk.face.geometry import signed_areas

    # The frames the CLI writes come from FaceView.frame (pipeline.Video.frames), which passes the depth.
    view = pipeline.FaceView.of(pipeline.fit_face(_photo("open_mouth_obama.jpg")), 256)
    head = tuple(HeadKey(0.05 * k, 10.0 * np.sin(k / 5), 6.0 * np.cos(k / 7), 1.5 * np.sin(k / 3)) for k in range(41))
    keys = (MouthKey(0.0, "rest"), MouthKey(0.4, "open"), MouthKey(0.9, "round"), MouthKey(1.4, "spread"))
    timeline = Timeline(2.0, keys, head=head, blinks_s=(1.0,), seed=4, jitter_px=1.0)
    triangles = view.face.mask.triangles
    neutral = signed_areas(view.face.mask.vertices_px, triangles)
    identical = 0
    for time_s in np.arange(0.0, 2.0, 0.05):
        vertices = view.pose(timeline, time_s)
        plain = view.render(vertices, view.tongue(timeline, time_s), view.gaze(timeline, time_s))
        ordered = view.frame(timeline, time_s)
        if not ((neutral > 0) & (signed_areas(vertices, triangles) <= 0)).any():
            assert np.array_equal(ordered, plain), time_s
            identical += 1
        else:
            assert (ordered != plain).any(axis=2).sum() <= 0.001 * plain.shape[0] * plain.shape[1], time_s
    assert identical >= 25  # of 40 frames
