"""The head turns in depth (issue #18): the face's depth, the 2.5D pose, and what a video shows of it."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.animate.head import SAFE_TURN_DEG, head_shape, move_head, turn_in_depth
from imagetalk.face.geometry import signed_areas
from imagetalk.face.mask import depth_px, fit_to_box, load_talk_mask

PHOTOS = Path(__file__).parent / "data" / "photos"
MASK = load_talk_mask()
NOSE_TIP = int(np.flatnonzero(MASK.landmark_ids == 1)[0])


def _photo(name: str) -> np.ndarray:
    path = PHOTOS / name
    if not path.exists():
        pytest.skip(f"{path} is missing")
    image = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2])


def _folds(vertices: np.ndarray, shape, triangles: np.ndarray) -> list[tuple[float, float, list[int]]]:
    """Every pose within ±12° yaw and ±8° pitch (1° steps) that turns a triangle of the face over."""
    neutral = signed_areas(vertices, triangles)
    checked = neutral > 1e-9 * neutral.max()
    found = []
    for yaw in np.arange(-12.0, 12.5, 1.0):
        for pitch in np.arange(-8.0, 8.5, 1.0):
            areas = signed_areas(move_head(vertices, shape, (yaw, pitch, 0.0)), triangles)
            bad = np.flatnonzero(checked & (areas <= 0))
            if len(bad):
                found.append((float(yaw), float(pitch), bad.tolist()))
    return found


@pytest.mark.parametrize("name", ["open_mouth_obama.jpg", "woman_grid_brbk7n.jpg", "neutral_man_grid_bbaf2n.jpg",
                                  "smile_teeth_biden.jpg"])
def test_no_triangle_folds_within_12_degrees_of_yaw_and_8_of_pitch(name: str) -> None:
    view = pipeline.FaceView.of(pipeline.fit_face(_photo(name)), 256)
    face, shape = view.face, view.poser.head
    assert _folds(face.mask.vertices_px, shape, face.mask.triangles) == []
    # The raw generic depth would fold the rims and the nose's sides: the flattening is what holds them.
    raw = head_shape(face.mask.vertices_px, depth_px(face.mask, MASK), view.poser.moving, NOSE_TIP,
                     face.mask.size_norm[0] * face.mask.image_size_px[0])
    assert _folds(face.mask.vertices_px, raw, face.mask.triangles)
    # A talking pose (an open mouth) folds nothing either.
    from imagetalk.types import MouthKey, Timeline

    posed = view.pose(Timeline(1.0, (MouthKey(0.0, "open"),)), 0.5)
    assert _folds(posed, shape, face.mask.triangles) == []


def test_a_box_fit_turns_with_the_generic_depth_and_the_guard_ring_stays() -> None:
    fitted = fit_to_box(MASK, (100.0, 120.0, 200.0, 260.0), (400, 500))
    vertices = fitted.vertices_px
    depth = depth_px(fitted, MASK)
    assert depth[NOSE_TIP] == pytest.approx(MASK.depth[NOSE_TIP] * fitted.size_norm[1] * 500)
    moving = MASK.roles == "face"
    shape = head_shape(vertices, depth, moving, NOSE_TIP, 200.0, MASK.triangles)
    assert SAFE_TURN_DEG[0] >= 12 and SAFE_TURN_DEG[1] >= 8
    assert _folds(vertices, shape, MASK.triangles) == []
    moved = move_head(vertices, shape, (10.0, 0.0, 0.0))
    assert np.array_equal(moved[~moving], vertices[~moving])
    # The nose comes round by about 0.7 face widths x sin 10°; the cheeks' rim barely moves.
    assert 0.10 * 200 < moved[NOSE_TIP, 0] - vertices[NOSE_TIP, 0] < 0.125 * 200
    turned, z = turn_in_depth(vertices, shape, 10.0, 0.0)
    assert np.array_equal(turned, moved) and np.array_equal(z[~moving], shape.depth_px[~moving])
    down = move_head(vertices, shape, (0.0, 8.0, 0.0))
    assert down[NOSE_TIP, 1] > vertices[NOSE_TIP, 1] + 0.08 * 200
    rolled = move_head(vertices, shape, (0.0, 0.0, 3.0, 2.0, -1.0))
    assert np.array_equal(rolled[~moving], vertices[~moving])
    assert np.allclose(move_head(vertices, shape, (0.0, 0.0, 0.0, 2.0, -1.0))[moving] - vertices[moving], (2.0, -1.0))


def test_the_timeline_file_holds_the_head_in_degrees_and_reads_old_unitless_poses() -> None:
    from imagetalk.animate.export import timeline_from_json, timeline_to_json
    from imagetalk.animate.life import LifeSettings, add_life
    from imagetalk.types import MouthKey, Timeline

    lively = add_life(Timeline(30.0, (MouthKey(0.0, "rest"),)), LifeSettings(head=2.0), seed=5)
    raw = timeline_to_json(lively)
    assert set(raw["head"][0]) == {"time", "yaw", "pitch", "roll", "x", "y"}
    assert timeline_from_json(raw).head == lively.head
    yaws = [k.yaw for k in lively.head]
    assert min(yaws) <= -6.0 and max(yaws) >= 6.0  # --head 2 turns at least ±6°
    old = dict(raw, head=[[0.0, 1.0, -1.0, 1.0], [0.05, 1.0, -1.0, 1.0]])
    key = timeline_from_json(old).head[0]
    assert (key.yaw, key.pitch, key.roll, key.x) == pytest.approx((2.005, -1.433, 1.432, 0.0), abs=0.01)


def test_the_picture_s_corners_stay_bit_identical_when_the_head_turns() -> None:
    from imagetalk.types import HeadKey, MouthKey, Timeline

    view = pipeline.FaceView.of(pipeline.fit_face(_photo("open_mouth_obama.jpg")), 256)
    still = view.frame(Timeline(1.0, (MouthKey(0.0, "rest"),)), 0.5)
    for yaw, pitch, roll in ((10.0, 0.0, 0.0), (-10.0, 6.0, 1.5), (6.0, -8.0, -1.5)):
        head = (HeadKey(0.0, yaw, pitch, roll), HeadKey(0.05, yaw, pitch, roll))
        turned = view.frame(Timeline(1.0, (MouthKey(0.0, "rest"),), head=head), 0.5)
        assert not np.array_equal(turned, still)
        for rows, cols in ((slice(0, 24), slice(0, 24)), (slice(0, 24), slice(-24, None)),
                           (slice(-24, None), slice(0, 24)), (slice(-24, None), slice(-24, None))):
            assert np.array_equal(turned[rows, cols], still[rows, cols])


# --------------------------------------------------------------------------- measured from outside, through the CLI

#: Held poses (yaw, pitch degrees), 0.8 s each with 0.2 s ramps between: what a replayed timeline commands.
HOLDS = ((0, 0), (-10, 5), (10, -5), (0, 6), (-6, -6), (6, 0), (10, 6), (-10, -6), (0, 0), (5, 3), (-5, -3))


def _commanded(times_s: np.ndarray) -> np.ndarray:
    """The commanded (yaw, pitch) at each time: the holds, ramped linearly over their first 0.2 s."""
    starts = 0.3 + 0.8 * np.arange(len(HOLDS))
    values = np.array(HOLDS, float)
    out = np.zeros((len(times_s), 2))
    for i, t in enumerate(times_s):
        k = int(np.clip(np.searchsorted(starts, t, side="right") - 1, -1, len(HOLDS) - 1))
        if k < 0:
            continue
        previous = values[k - 1] if k > 0 else np.zeros(2)
        out[i] = previous + (values[k] - previous) * min(1.0, (t - starts[k]) / 0.2)
    return out


def _nose_figures(video: Path, eye_line: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per decoded frame: its time, the nose tip's offset from the cheeks' midpoint (face widths) and the nose
    tip's height between the eye line and the chin (0 at the eyes, 1 at the chin), or with ``eye_line`` the eye
    line's height in the frame in eye distances (the head turns down about a point behind the face, so its
    front goes down; neither the jaw nor the lips move it, as they move the nose tip and the chin)."""
    import av

    from imagetalk.face.landmarks import find_faces

    times, across, down = [], [], []
    with av.open(str(video)) as container:
        stream = container.streams.video[0]
        for frame in container.decode(stream):
            faces = find_faces(frame.to_ndarray(format="rgb24"))
            if not faces:
                continue
            p = faces[0].points_px
            width = p[454, 0] - p[234, 0]
            eyes_y = p[[33, 133, 263, 362], 1].mean()
            times.append(float(frame.time))
            across.append((p[1, 0] - (p[234, 0] + p[454, 0]) / 2) / width)
            eyes = np.hypot(*(p[[263, 362]].mean(axis=0) - p[[33, 133]].mean(axis=0)))
            down.append(eyes_y / eyes if eye_line else (p[1, 1] - eyes_y) / (p[152, 1] - eyes_y))
    return np.array(times), np.array(across), np.array(down)


@pytest.mark.slow
def test_the_video_s_nose_follows_the_timeline_s_yaw_and_pitch(tmp_path: Path) -> None:
    import json
    import subprocess

    from test_eyes import _cli, _say

    from imagetalk.animate.head import HEAD_SAMPLE_HZ

    _video, timeline = _say(tmp_path, _photo("open_mouth_obama.jpg"))
    written = json.loads(timeline.read_text(encoding="utf-8"))
    samples = np.arange(0.0, written["duration"] + 0.1, 1.0 / HEAD_SAMPLE_HZ)
    written["head"] = [{"time": float(t), "yaw": float(y), "pitch": float(p), "roll": 0.0, "x": 0.0, "y": 0.0}
                       for t, (y, p) in zip(samples, _commanded(samples), strict=True)]
    written["jitter_px"], written["gaze"] = 0.0, []
    timeline.write_text(json.dumps(written), encoding="utf-8")
    video = tmp_path / "replayed.mp4"
    done = subprocess.run([_cli(), "say", str(tmp_path / "face.png"), "--from-timeline", str(timeline), "--voice",
                           "espeak", "--size", "512", "-o", str(video)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    times, across, down = _nose_figures(video)
    commanded = _commanded(times)
    assert len(times) > 100
    yaw_r = np.corrcoef(commanded[:, 0], across)[0, 1]
    pitch_r = np.corrcoef(commanded[:, 1], down)[0, 1]
    spread = across[commanded[:, 0] >= 9.5].mean() - across[commanded[:, 0] <= -9.5].mean()
    print(f"yaw r {yaw_r:.3f}, spread {spread:.3f} face widths over ±10°, pitch r {pitch_r:.3f}")
    assert yaw_r >= 0.7
    assert spread >= 0.08
    assert pitch_r >= 0.5


def test_pose_holds_the_head_and_bad_values_say_so_in_one_line() -> None:
    from imagetalk.animate.head import head_pose
    from imagetalk.animate.life import LifeSettings, add_life, parse_pose
    from imagetalk.errors import SettingsError
    from imagetalk.types import MouthKey, Timeline

    held = add_life(Timeline(20.0, (MouthKey(0.0, "rest"),)), LifeSettings(pose=parse_pose("8,2,-1")), seed=3)
    for t in (0.0, 7.3, 19.9):
        assert head_pose(held.head, t) == (8.0, 2.0, -1.0, 0.0, 0.0)
    for text in ("8,2", "a,b,c", "20,0,0", "0,9,0"):
        with pytest.raises(SettingsError, match="--pose") as error:
            LifeSettings(pose=parse_pose(text))
        assert "\n" not in str(error.value)


# --------------------------------------------------------------------------- nods that follow the speech

def _syllables(lengths_s, tones="1", gap_after=()):
    """Timed syllables of the given lengths, back to back, with a 0.4 s pause after the given indices."""
    from imagetalk.types import TimedSyllable

    out, t = [], 0.5
    for i, length in enumerate(lengths_s):
        out.append(TimedSyllable("字", f"ma{tones[i % len(tones)]}", t, t + length, ("open",)))
        t += length + (0.4 if i in gap_after else 0.0)
    return tuple(out)


def test_nods_fall_on_phrase_ends_and_stressed_syllables_3_to_7_degrees_deep() -> None:
    from imagetalk.animate.head import speech_nods

    lengths = [0.18] * 40
    lengths[5] = lengths[17] = 0.3  # two long syllables: stressed
    syllables = _syllables(lengths, gap_after=(11, 23, 39))
    ends = [syllables[i].end_s for i in (11, 23, 39)]
    finals = stressed = 0
    for seed in range(200):
        nods = speech_nods(syllables, ends, seed)
        assert all(3.0 <= n.depth_deg <= 7.0 for n in nods)
        assert all(b.time_s - a.time_s >= 0.9 for a, b in zip(nods, nods[1:], strict=False))
        on = {round(n.time_s, 6) for n in nods}
        for i, syllable in enumerate(syllables):
            if round(syllable.start_s + (syllable.end_s - syllable.start_s) / 3, 6) in on:
                assert i in (11, 23, 39, 5, 17)  # nowhere else
        finals += sum(n.final for n in nods)
        stressed += sum(not n.final for n in nods)
    assert 0.7 <= finals / 600 <= 0.9
    assert 0.35 <= stressed / 400 <= 0.55
    # A neutral-tone syllable is never stressed, however long.
    neutral = _syllables(lengths, tones="5", gap_after=())
    assert all(n.final for seed in range(50) for n in speech_nods(neutral, [], seed))


def test_more_speech_keeps_the_nods_of_its_beginning() -> None:
    from imagetalk.animate.head import speech_nods

    lengths = [0.18, 0.2, 0.3, 0.17, 0.19, 0.35, 0.2, 0.18] * 4
    syllables = _syllables(lengths, gap_after=(7, 15, 23, 31))
    ends = [syllables[i].end_s for i in (7, 15, 23, 31)]
    for seed in range(20):
        whole = speech_nods(syllables, ends, seed)
        first = speech_nods(syllables[:16], ends[:2], seed)
        assert whole[:len(first)] == first


def test_the_head_curve_carries_the_nods_scaled_by_head_strength() -> None:
    import dataclasses as dc

    from imagetalk.animate.head import _nod_shape, head_curve, speech_nods
    from imagetalk.animate.life import LifeSettings, add_life, phrase_spans
    from imagetalk.types import MouthKey, Timeline

    syllables = _syllables([0.2] * 30, gap_after=(9, 19, 29))
    timeline = Timeline(syllables[-1].end_s + 1.0, (MouthKey(0.0, "rest"),), syllables=syllables)
    nods = speech_nods(syllables, [end for _s, end in phrase_spans(timeline)], 4)
    assert nods
    for strength in (1.0, 2.0):
        settings = LifeSettings(head=strength, gaze="off")
        lively = add_life(timeline, settings, seed=4)
        drift = head_curve(timeline.duration_s, 4, strength, [(s.start_s, s.end_s) for s in syllables])
        times = np.array([k.time_s for k in lively.head])
        expected = sum(strength * n.depth_deg * _nod_shape(times, n.time_s) for n in nods)
        nodding = np.array([k.pitch for k in lively.head]) - np.array([k.pitch for k in drift])
        np.testing.assert_allclose(nodding, np.clip(np.array([k.pitch for k in drift]) + expected, -10, 10)
                                   - np.array([k.pitch for k in drift]), atol=1e-9)
        assert nodding.max() >= 2.5 * strength
    assert add_life(timeline, dc.replace(LifeSettings(head=0.0)), seed=4).head == ()


@pytest.mark.slow
def test_the_video_s_eyes_dip_with_the_nods(tmp_path: Path) -> None:
    """A natural run: the eyes, found by the landmark model on the decoded frames, go down when the
    timeline's pitch does, and at the nods."""
    import json

    from test_eyes import _say

    from imagetalk.animate.head import head_at

    text = "今天天氣很好。我們一起去公園散步吧。你看那邊的湖水多麼清澈。山上的樹也都綠了。"
    video, timeline = _say(tmp_path, _photo("smile_teeth_biden.jpg"), "--gaze", "off", "--jitter", "0", "--no-blink",
                           "--seed", "2", text=text)
    written = json.loads(timeline.read_text(encoding="utf-8"))
    from imagetalk.animate.export import timeline_from_json
    from imagetalk.animate.head import speech_nods
    from imagetalk.animate.life import phrase_spans

    replayed = timeline_from_json(written)
    nods = speech_nods(replayed.syllables, [end for _s, end in phrase_spans(replayed)], replayed.seed)
    assert len(nods) >= 2
    times, _across, down = _nose_figures(video, eye_line=True)
    pitch = np.array([head_at(replayed.head, t)[1] for t in times])
    r = np.corrcoef(pitch, down)[0, 1]

    def mean(start: float, end: float) -> float:
        return float(down[(times >= start) & (times <= end)].mean())

    # Deepest against just before the nod began, each averaged over a few frames (the landmark model's eyes
    # wander by about 0.02 eye distances from frame to frame).
    dips = np.array([mean(n.time_s - 0.07, n.time_s + 0.07) - mean(n.time_s - 0.45, n.time_s - 0.25) for n in nods])
    print(f"pitch r {r:.3f}; the eyes' dips at the nods {np.round(dips, 4).tolist()} eye distances")
    assert r >= 0.7
    assert np.median(dips) > 0.02 and (dips > 0).mean() >= 0.6
