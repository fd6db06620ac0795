"""Mask files that broke ``load_fitted_mask`` under fuzzing (``fuzz/fuzz_mask.py``).

Most were a traceback instead of a one-line ``MaskFileError`` (exit code 6): Python's json module turns a
number with thousands of digits into ``ValueError`` and a deeply nested array into ``RecursionError``; an
integer beyond the float range (JSON has no size limit, and the schema's ``number`` accepts it) made the
conversion to floats raise ``OverflowError``; a coordinate near 1e308 overflowed with a numpy warning when
scaled to a larger image. And a face vertex far outside the image was accepted although moving it to the
image's edge folded its triangle.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from imagetalk.errors import MaskFileError
from imagetalk.face.mask import fit_to_box, load_fitted_mask, load_talk_mask, save_fitted_mask, signed_areas
from imagetalk.types import TalkMask

MASK = load_talk_mask()
SIZE = (512, 512)
HUGE = "1" + "0" * 400  # an integer JSON allows and no float holds
TOO_MANY_DIGITS = "1" + "0" * 5000  # past Python's 4300-digit limit for int("...")
DEEP = "[" * 5000 + "]" * 5000


@pytest.fixture(scope="module")
def valid_text(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("mask") / "valid.json"
    save_fitted_mask(fit_to_box(MASK, (150, 120, 200, 260), SIZE), path)
    return path.read_text(encoding="utf-8")


def _with(valid_text: str, field: str, value_text: str, index: int | None = None) -> str:
    """The valid mask's JSON with one field (or one element of it) replaced by raw JSON text."""
    raw = json.loads(valid_text)
    marker = "__REPLACED__"
    if index is None:
        raw[field] = marker
    elif field == "vertices":
        raw[field][index][0] = marker
    else:
        raw[field][index] = marker
    return json.dumps(raw).replace(f'"{marker}"', value_text)


def _load(tmp_path, text: str):
    path = tmp_path / "mask.json"
    path.write_text(text, encoding="utf-8")
    return load_fitted_mask(path, MASK, SIZE)


def test_the_valid_mask_loads(tmp_path, valid_text):
    assert _load(tmp_path, valid_text).vertices_px.shape == MASK.vertices.shape


@pytest.mark.parametrize(("field", "index", "value", "message"), [
    ("vertices", 5, TOO_MANY_DIGITS, "digits"),
    ("angle", None, TOO_MANY_DIGITS, "digits"),
    ("source", None, DEEP, "deeply"),
    ("vertices", None, DEEP, "deeply"),
    ("vertices", 5, HUGE, "'vertices'"),
    ("vertices", 5, "-" + HUGE, "'vertices'"),
    ("base", 0, HUGE, "'base'"),
    ("size", 1, HUGE, "'size'"),
    ("angle", None, HUGE, "'angle'"),
    ("image_size", 0, HUGE, "'image_size'"),
    ("image_size", 1, HUGE, "'image_size'"),
])  # fmt: skip
def test_absurd_numbers_and_nesting_are_a_mask_file_error(tmp_path, valid_text, field, index, value, message):
    with pytest.raises(MaskFileError, match=message) as caught:
        _load(tmp_path, _with(valid_text, field, value, index))
    text = str(caught.value)
    assert "\n" not in text and len(text) < 400, text  # one line, and the number is not printed in full


def test_the_same_picture_at_a_huge_resolution_is_still_only_scaled(tmp_path, valid_text):
    """A mask saved at another resolution of the same picture passes the (now exact, integer) aspect check."""
    raw = json.loads(valid_text)
    raw["image_size"] = [1024, 1024]
    assert _load(tmp_path, json.dumps(raw)).vertices_px.max() < SIZE[0]


def test_a_vertex_that_overflows_when_scaled_is_refused_without_a_numpy_warning(tmp_path, valid_text):
    """1e308 is finite, but twice it is not: scaling a 256 px mask to 512 px overflowed with a RuntimeWarning."""
    raw = json.loads(valid_text)
    raw["image_size"] = [256, 256]
    raw["vertices"][3][1] = 1e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MaskFileError, match="too large to scale"):
            _load(tmp_path, json.dumps(raw))


def test_a_face_vertex_far_outside_the_image_whose_clamping_folds_its_triangle_is_refused(tmp_path):
    """The file's triangle is counter-clockwise; moving its third vertex (3440, -571) to the image's corner
    (1023, 0) turns it over. The loader checked for folds before that move only, and accepted a folded mask."""
    one = TalkMask(vertices=np.array([[0.5, 0.5], [0.4, 0.6], [1.0, 0.0]]), triangles=np.array([[0, 1, 2]]),
                   landmark_ids=np.array([1, 2, 3]), roles=np.array(["face", "face", "face"]))
    vertices = [[647.06, 267.74], [593.39, 287.6], [3439.59, -571.09]]
    assert signed_areas(np.array(vertices), one.triangles)[0] > 0
    path = tmp_path / "mask.json"
    path.write_text(json.dumps({"format": "imagetalk.fitted_mask", "version": 2, "image_size": [1024, 1024],
                                "base": [0.5, 0.2], "size": [0.3, 0.3], "angle": 0.0, "vertices": vertices}))
    with pytest.raises(MaskFileError, match="moving them to its edge folds"):
        load_fitted_mask(path, one, (1024, 1024))


def test_face_vertices_a_little_outside_are_still_moved_to_the_edge(tmp_path):
    """The new fold check after the move must not refuse the ordinary case: a face touching the top edge."""
    path = tmp_path / "touching.json"
    save_fitted_mask(fit_to_box(MASK, (150, 0, 200, 260), SIZE), path)
    raw = json.loads(path.read_text(encoding="utf-8"))
    face = np.flatnonzero(MASK.roles == "face")
    top = face[np.argmin(np.array(raw["vertices"])[face, 1])]
    assert raw["vertices"][top][1] == 0.0
    raw["vertices"][top][1] = -0.5  # half a pixel above the image: no triangle turns over
    fitted = _load(tmp_path, json.dumps(raw))
    assert fitted.vertices_px[top, 1] == 0.0


@pytest.mark.parametrize("text", [DEEP, f'{{"version": {TOO_MANY_DIGITS}}}'])
def test_other_json_files_refuse_absurd_nesting_and_digits_too(tmp_path, text):
    # The same two crashes reached every JSON file through files.read_json: timelines and expression pools.
    from imagetalk.errors import ImageTalkError, TimelineFileError
    from imagetalk.face.mask import load_user_expressions
    from imagetalk.pipeline import expression_pool, load_timeline

    path = tmp_path / "bad.json"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TimelineFileError, match="too deeply|too many digits"):
        load_timeline(path)
    with pytest.raises(ImageTalkError, match="too deeply|too many digits"):
        load_user_expressions(path, expression_pool())
