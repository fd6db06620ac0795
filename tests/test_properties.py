"""Property tests (hypothesis): any input gives our own error or a valid result.

Covers the text front end (``decode_text``, ``to_items``), the mask loader on mutated files,
drag-with-force, and the timeline (``build_timeline`` on random spans, ``timeline_from_json`` on mutated
data). Each test runs at most 100 examples and no deadline-sensitive work, so the file stays fast.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from imagetalk.errors import ImageTalkError, MaskFileError, TimelineFileError
from imagetalk.text.decode import decode_text
from imagetalk.text.syllables import to_items
from imagetalk.types import Pause, Syllable

FAST = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ENCODINGS = st.sampled_from([None, "utf-8", "cp950", "big5hkscs", "utf-16", "latin-1", "ascii", "nope"])

# Text that reaches the interesting branches: Han characters (common and rare), digits, Latin capitals
# and lower case, full- and half-width punctuation, whitespace, emoji, controls, bidi marks, surrogates.
_PIECES = st.sampled_from(list("你好我是一不銀行長江了的重要説话") + ["2024年3月5日", "10:30", "3.14", "50%",
                          "ABC", "abc", "。", "，", "！？", "……", " ", "\n", "\t", "\u3000", "😀", "\x00", "\x1b",
                          "\u200f", "\u202e", "\ufeff", "㤀", "𠀀", "-", "/", "$100", "第1"])
TEXT = st.one_of(st.text(max_size=40), st.lists(_PIECES, max_size=12).map("".join))


def _valid_items(items) -> None:
    assert isinstance(items, tuple) and items
    assert any(isinstance(item, Syllable) for item in items)
    for item in items:
        assert isinstance(item, (Syllable, Pause))
        if isinstance(item, Syllable):
            assert item.spoken and item.spoken[-1] in "12345", item
        else:
            assert math.isfinite(item.seconds) and item.seconds >= 0, item


# ---------------------------------------------------------------- text


@FAST
@given(st.binary(max_size=64), ENCODINGS)
def test_decode_text_gives_text_or_our_error(data, encoding):
    try:
        text = decode_text(data, encoding)
    except ImageTalkError:
        return
    assert isinstance(text, str) and not text.startswith("\ufeff")


@FAST
@given(st.text(max_size=40))
def test_utf8_round_trips(text):
    assert decode_text(text.encode("utf-8")) == text.removeprefix("\ufeff")


@FAST
@given(st.text(alphabet=st.sampled_from("你好我是一不銀行長江了的重要碁銹裏墻恒粧嫺。，！ABC123"), max_size=30))
def test_big5_round_trips(text):
    assert decode_text(text.encode("cp950"), "cp950") == text
    assert decode_text(text.encode("cp950")) == text


@FAST
@given(TEXT)
@example("")
@example("\x00\x00")
@example("😀" * 5)
@example("\ud800")  # a lone surrogate, as str can hold
def test_to_items_gives_syllables_or_our_error(text):
    try:
        items = to_items(text)
    except ImageTalkError:
        return
    _valid_items(items)


@FAST
@given(st.binary(max_size=48))
def test_to_items_on_bytes_gives_syllables_or_our_error(data):
    try:
        items = to_items(data)
    except ImageTalkError:
        return
    _valid_items(items)


# ---------------------------------------------------------------- the mask loader


@pytest.fixture(scope="module")
def mask_setup():
    from imagetalk.face.mask import fit_to_box, load_talk_mask, save_fitted_mask

    generic = load_talk_mask()
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "m.json"
        save_fitted_mask(fit_to_box(generic, (150, 90, 200, 260), (512, 512)), path)
        yield generic, json.loads(path.read_text()), Path(folder)


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-10**20, 10**20) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=4), children, max_size=3),
    max_leaves=8)


def _mutate(raw, path: list, value):
    """Replace the value found by following ``path`` (indices taken modulo the container's size)."""
    node = raw
    for step_index, step in enumerate(path):
        last = step_index == len(path) - 1
        if isinstance(node, dict) and node:
            key = sorted(node)[step % len(node)]
        elif isinstance(node, list) and node:
            key = step % len(node)
        else:
            return raw
        if last or not isinstance(node[key], (dict, list)):
            node[key] = value
            return raw
        node = node[key]
    return raw


@FAST
@given(st.lists(st.integers(0, 400), min_size=1, max_size=3), JSON_VALUES, st.booleans())
def test_mask_loader_gives_a_mask_or_mask_file_error(mask_setup, path, value, drop):
    from imagetalk.face.mask import load_fitted_mask

    generic, good, folder = mask_setup
    raw = json.loads(json.dumps(good))
    if drop:
        raw.pop(sorted(raw)[path[0] % len(raw)])
    else:
        raw = _mutate(raw, path, value)
    file = folder / "mutated.json"
    file.write_text(json.dumps(raw))
    with np.errstate(all="ignore"):
        try:
            fitted = load_fitted_mask(file, generic, (512, 512))
        except MaskFileError:
            return
    assert fitted.vertices_px.shape == generic.vertices.shape
    assert np.isfinite(fitted.vertices_px).all()


@FAST
@given(st.binary(max_size=200))
def test_mask_loader_on_garbage_bytes(mask_setup, data):
    from imagetalk.face.mask import load_fitted_mask

    generic, _, folder = mask_setup
    file = folder / "garbage.json"
    file.write_bytes(data)
    with pytest.raises(MaskFileError):
        load_fitted_mask(file, generic, (512, 512))


# ---------------------------------------------------------------- drag-with-force

COORD = st.floats(0.0, 1.0)


@FAST
@given(st.lists(st.tuples(COORD, COORD), min_size=1, max_size=30), st.integers(0, 1000),
       st.tuples(st.floats(-2.0, 3.0), st.floats(-2.0, 3.0)),
       st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(1, 200), st.floats(1, 200)))
def test_drag_with_force_guarantees(points, which, target_unit, box):
    from imagetalk.face.edit import drag_with_force

    x, y, w, h = box
    inside = np.array(points) * [w, h] + [x, y]
    corners = np.array([[x, y], [x + w, y], [x, y + h], [x + w, y + h]])
    outside = np.array([[x - 5, y - 5], [x + w + 7, y + h / 2]])
    vertices = np.concatenate([corners, inside, outside])
    index = 4 + which % len(inside)
    # A T on the box's upper or left side is bug 8 (test_drag_from_the_top_side_keeps_the_corners).
    assume((vertices[index] - [x, y] > 1e-9 * (w + h)).all())
    target = np.array(target_unit) * [w, h] + [x, y]
    moved = drag_with_force(vertices, (x, y, w, h), index, target)
    clipped = np.clip(target, [x, y], [x + w, y + h])
    assert np.isfinite(moved).all()
    assert np.array_equal(moved[index], clipped)  # T lands exactly at the clipped target
    assert np.allclose(moved[:4], corners, atol=1e-9 * (w + h))  # the box's corners never move
    assert np.array_equal(moved[-2:], outside)  # nor does anything beyond the box
    lo, hi = np.array([x, y]) - 1e-9 * (w + h), np.array([x + w, y + h]) + 1e-9 * (w + h)
    assert ((moved[4:-2] >= lo) & (moved[4:-2] <= hi)).all()  # inside stays inside
    # Each axis is mapped monotonically: no two vertices swap order along x or along y.
    for axis in (0, 1):
        before, after = vertices[:-2, axis], moved[:-2, axis]
        strictly_less = before[:, None] < before[None, :]
        assert (after[:, None] <= after[None, :] + 1e-9 * (w + h))[strictly_less].all()


def test_drag_from_the_top_side_keeps_the_corners():
    from imagetalk.face.edit import drag_with_force

    vertices = np.array([[0.0, 0.0], [4.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 4.0], [4.0, 4.0]])
    moved = drag_with_force(vertices, (0, 0, 4, 4), 2, (2.0, 1.0))  # T on the top side, dragged down 1
    assert moved[2].tolist() == [2.0, 1.0]
    assert moved[[0, 1, 4, 5]].tolist() == vertices[[0, 1, 4, 5]].tolist()  # the corners stay


@pytest.fixture(scope="module")
def fitted_face():
    from imagetalk.face.edit import fitted_box
    from imagetalk.face.mask import fit_to_box, load_talk_mask

    generic = load_talk_mask()
    fitted = fit_to_box(generic, (150, 90, 200, 260), (512, 512))
    return generic, fitted, fitted_box(fitted)


@FAST
@given(st.integers(0, 10_000), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05))
def test_small_drags_on_the_talk_mask_do_not_fold(fitted_face, which, dx, dy):
    """A drag of up to 5 % of the face box never folds a triangle of the real mask."""
    from imagetalk.face.edit import drag_fitted
    from imagetalk.face.mask import signed_areas

    generic, fitted, (_, _, w, h) = fitted_face
    faces = np.flatnonzero(generic.roles == "face")
    index = int(faces[which % len(faces)])
    start = fitted.vertices_px[index]
    dragged = drag_fitted(fitted, generic, index, (start[0] + dx * w, start[1] + dy * h))
    assert np.isfinite(dragged.vertices_px).all()
    assert (signed_areas(dragged.vertices_px, generic.triangles) > -1e-6).all()


# ---------------------------------------------------------------- timelines


@pytest.fixture(scope="module")
def sample_items():
    return to_items("你好，我是圖像說話。給我一張臉，我就能說中文！一不小心。")


@FAST
@given(st.data(), st.sampled_from(["continuous", "neutral"]))
def test_build_timeline_keys_are_in_time_order(sample_items, data, coarticulation):
    from imagetalk.animate.timing import TimingRules, build_timeline
    from imagetalk.animate.visemes import viseme

    count = data.draw(st.integers(1, len(sample_items)))
    items = sample_items[:count]
    gaps = data.draw(st.lists(st.floats(0.0, 0.5), min_size=count, max_size=count))
    lengths = data.draw(st.lists(st.floats(0.0, 1.0), min_size=count, max_size=count))
    spans, now = [], data.draw(st.floats(0.0, 0.5))
    for gap, length in zip(gaps, lengths, strict=True):
        now += gap
        spans.append((now, now + length))
        now += length
    duration = now + data.draw(st.floats(0.0, 1.0))
    shapes = [viseme(item.initial, item.final) if isinstance(item, Syllable) else () for item in items]
    timeline = build_timeline(items, spans, shapes, duration, TimingRules(coarticulation=coarticulation))
    times = [key.time_s for key in timeline.keys]
    assert all(math.isfinite(t) for t in times)
    assert times == sorted(times)
    assert timeline.keys[0].shape == "rest" and timeline.keys[-1].shape == "rest"
    assert all(0.0 <= key.weight <= 1.0 + 1e-9 for key in timeline.keys)
    starts = [s.start_s for s in timeline.syllables]
    assert starts == sorted(starts)


@pytest.fixture(scope="module")
def good_timeline():
    from imagetalk.animate.export import timeline_to_json
    from imagetalk.pipeline import Settings, animate, speak

    return timeline_to_json(animate(speak("你好，大家好。", "espeak"), Settings(voice="espeak")))


@FAST
@given(st.lists(st.integers(0, 400), min_size=1, max_size=4), JSON_VALUES)
def test_timeline_from_json_raises_only_timeline_file_error(good_timeline, path, value):
    from imagetalk.animate.export import timeline_from_json
    from imagetalk.face.mask import load_expressions

    raw = _mutate(json.loads(json.dumps(good_timeline)), path, value)
    try:
        timeline_from_json(raw, known_shapes=load_expressions().names)
    except TimelineFileError:
        return


@FAST
@given(st.sampled_from([("duration", -1.0), ("duration", 1e12), ("head", [[0.0, 50.0, 0.0, 0.0]]),
                        ("emotions", [{"start": 0, "end": 1, "name": "smug", "strength": 1}])]))
def test_timeline_from_json_rejects_what_cannot_be_rendered(good_timeline, change):
    from imagetalk.animate.export import timeline_from_json

    field, value = change
    raw = dict(good_timeline, **{field: value})
    with pytest.raises(TimelineFileError):
        timeline_from_json(raw)
