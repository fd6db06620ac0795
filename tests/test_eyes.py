"""Issue 17: eyes alive, checked from outside on rendered frames and on the written video.

The iris and the lids are measured with the face landmark model run on the frames (``tests/eye_metrics.py``),
never with the renderer's own vertices or the iris it was given.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import eye_metrics as em
import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.face.landmarks import find_faces
from imagetalk.face.mask import load_talk_mask
from imagetalk.types import GazeKey, MouthKey, Timeline

PHOTOS = Path(__file__).parent / "data" / "photos"
GROUPS = load_talk_mask().groups
REST = (MouthKey(0.0, "rest"),)


def _photo(name: str) -> np.ndarray:
    path = PHOTOS / name
    if not path.exists():
        pytest.skip(f"{path} is missing")
    return cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)


def _view(image: np.ndarray, size: int = 512) -> pipeline.FaceView:
    even = np.ascontiguousarray(image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2])
    return pipeline.FaceView.of(pipeline.fit_face(even), size)


def _looking(view: pipeline.FaceView, x: float, y: float, blink_at: float | None = None) -> np.ndarray:
    """A still frame looking ``x, y`` degrees, optionally ``blink_at`` seconds into a blink."""
    blinks = () if blink_at is None else (0.5 - blink_at,)
    return view.frame(Timeline(1.0, REST, blinks_s=blinks, gaze=(GazeKey(0.0, x, y),)), 0.5)


def _figures(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    faces = find_faces(frame)
    assert faces, "the landmark model finds the face"
    return em.eye_figures(frame, faces[0].points_px)


PHOTO_NAMES = ["open_mouth_obama.jpg", "woman_grid_brbk7n.jpg", "smile_teeth_biden.jpg"]


# --------------------------------------------------------------------------- the iris


@pytest.mark.parametrize("name", PHOTO_NAMES)
def test_the_iris_follows_the_gaze_from_side_to_side(name: str) -> None:
    view = _view(_photo(name))
    left, _ = _figures(_looking(view, -20.0, 0.0))
    ahead, _ = _figures(_looking(view, 0.0, 0.0))
    right, _ = _figures(_looking(view, 20.0, 0.0))
    # Both eyes, as a share of the eye's width: towards the image's left, then its right.
    assert (left < ahead).all() and (ahead < right).all(), (left, ahead, right)
    assert (right - left).min() >= 0.08


def test_a_gaze_changes_nothing_outside_the_eyes(astronaut: np.ndarray) -> None:
    view = _view(astronaut)
    ahead = _looking(view, 0.0, 0.0)
    # The eyes' own lids are drawn by the warp at rest; a sideways look moves only the iris.
    aside = _looking(view, 18.0, 0.0)
    changed = np.argwhere((ahead != aside).any(axis=2))
    assert len(changed) > 20, "the iris moved"
    faces = find_faces(ahead)
    allowed = np.zeros(ahead.shape[:2], np.uint8)
    for contour in em.EYE_CONTOURS:
        cv2.fillPoly(allowed, [np.round(faces[0].points_px[list(contour)]).astype(np.int32)], 1)
    # The outside model's eye contour, grown by a few pixels for its own error: no iris on the skin.
    allowed = cv2.dilate(allowed, np.ones((9, 9), np.uint8)).astype(bool)
    outside = changed[~allowed[changed[:, 0], changed[:, 1]]]
    assert len(outside) == 0, f"{len(outside)} pixels changed outside the eyes"


def test_only_the_eyes_change_when_only_the_gaze_changes_in_a_talking_frame(astronaut: np.ndarray) -> None:
    view = _view(astronaut, 256)
    speaking = Timeline(1.0, (MouthKey(0.0, "open"),), gaze=(GazeKey(0.0, 0.0, 0.0),))
    looking = Timeline(1.0, (MouthKey(0.0, "open"),), gaze=(GazeKey(0.0, -15.0, 0.0),))
    a, b = view.frame(speaking, 0.5), view.frame(looking, 0.5)
    changed = np.argwhere((a != b).any(axis=2))
    eyes = view.renderer.to_output(view.pose(speaking, 0.5))[list(GROUPS["right_eye"]) + list(GROUPS["left_eye"])]
    width = np.ptp(eyes[:, 0])
    (x0, y0), (x1, y1) = eyes.min(axis=0) - 0.15 * width, eyes.max(axis=0) + 0.15 * width
    assert len(changed) > 0
    assert (changed[:, 1] >= x0).all() and (changed[:, 1] <= x1).all()
    assert (changed[:, 0] >= y0).all() and (changed[:, 0] <= y1).all()


def test_the_upper_lid_follows_a_look_down(astronaut: np.ndarray) -> None:
    view = _view(astronaut)
    lid = list(GROUPS["right_eye_upper"])[2:-2]
    up = view.pose(Timeline(1.0, REST, gaze=(GazeKey(0.0, 0.0, 12.0),)), 0.5)[lid, 1]
    down = view.pose(Timeline(1.0, REST, gaze=(GazeKey(0.0, 0.0, -12.0),)), 0.5)[lid, 1]
    radius = view.face.mask.irises[0].radius_px
    # A third of the iris's travel, 1.03 x diameter x (sin 12 deg - sin -12 deg), at the lid's middle.
    expected = 1.03 * 2 * radius * 2 * np.sin(np.radians(12)) / 3
    assert (down - up).max() == pytest.approx(expected, rel=0.1)


def test_a_drawn_iris_moves_too(shared_faces: Path) -> None:
    view = _view(cv2.cvtColor(cv2.imread(str(shared_faces / "cm1.png")), cv2.COLOR_BGR2RGB))
    assert all(iris is not None for iris in view.face.mask.irises)
    left, _ = _figures(_looking(view, -20.0, 0.0))
    right, _ = _figures(_looking(view, 20.0, 0.0))
    assert (right - left).min() >= 0.08


def test_a_drawn_iris_wider_than_its_found_circle_leaves_no_crescent(shared_faces: Path) -> None:
    """Einstein's drawn irises are wider than the circles found in them: the dark pixels joined to the circle
    go with it, so a look aside leaves white where the drawn iris was, not a dark crescent."""
    view = _view(cv2.cvtColor(cv2.imread(str(shared_faces / "einstein_01.png")), cv2.COLOR_BGR2RGB))
    for look, side in ((20.0, -1.0), (-20.0, 1.0)):
        frame = _looking(view, look, 0.0).astype(np.float64).mean(axis=2)
        for iris in view.face.mask.irises:
            assert iris is not None
            (cx, cy), = view.renderer.to_output(np.array([iris.centre_px]))
            radius = iris.radius_px * view.size_px[1] / view.face.image.shape[0]
            # Where the iris's far edge was, a little beyond its found circle, on the side it moved away from.
            x = int(round(cx + side * 1.15 * radius))
            left_behind = frame[int(cy - 0.3 * radius):int(cy + 0.3 * radius) + 1, x - 1:x + 2]
            assert left_behind.mean() > 150, (look, iris, left_behind.mean())


# --------------------------------------------------------------------------- the lids


@pytest.mark.parametrize("name", PHOTO_NAMES + ["older_woman_grid_lwbsza.jpg", "open_mouth_grid_swiz3n.jpg"])
def test_a_blink_closes_the_lids(name: str) -> None:
    view = _view(_photo(name))
    _, opened = _figures(_looking(view, 0.0, 0.0))
    _, shut = _figures(_looking(view, 0.0, 0.0, blink_at=0.07))
    # The landmark model reads a fully shut eye of these small photos at 0.6-0.8 of open (without any
    # eye at all, skin only, it reads 0.7-0.8): it never reaches the 0.3-0.5 it gives real closed eyes.
    assert (shut / opened).max() <= 0.82, shut / opened


def test_a_drawn_eye_reads_closed(shared_faces: Path) -> None:
    view = _view(cv2.cvtColor(cv2.imread(str(shared_faces / "cm1.png")), cv2.COLOR_BGR2RGB))
    _, opened = _figures(_looking(view, 0.0, 0.0))
    _, shut = _figures(_looking(view, 0.0, 0.0, blink_at=0.07))
    assert (shut / opened).max() <= 0.65


def test_a_shut_lid_shows_no_eye(astronaut: np.ndarray) -> None:
    """At the lowest point of a blink no white and no iris is left between the lids."""
    view = _view(astronaut)
    ahead = _looking(view, 0.0, 0.0)
    shut = _looking(view, 0.0, 0.0, blink_at=0.07)
    faces = find_faces(ahead)
    for contour in em.EYE_CONTOURS:
        inside = np.zeros(ahead.shape[:2], np.uint8)
        cv2.fillPoly(inside, [np.round(faces[0].points_px[list(contour)]).astype(np.int32)], 1)
        inside = cv2.erode(inside, np.ones((3, 3), np.uint8)).astype(bool)
        grey_open = cv2.cvtColor(ahead, cv2.COLOR_RGB2GRAY)[inside].astype(float)
        grey_shut = cv2.cvtColor(shut, cv2.COLOR_RGB2GRAY)[inside].astype(float)
        # Open, the eye spans white and dark iris; shut, the lid's skin is even, with only the lash line dark.
        assert np.percentile(grey_shut, 90) - np.percentile(grey_shut, 25) < 0.6 * (
            np.percentile(grey_open, 90) - np.percentile(grey_open, 10))


# --------------------------------------------------------------------------- through the command line


def _cli() -> str:
    beside = Path(sys.executable).parent / "imagetalk"
    return str(beside) if beside.exists() else "imagetalk"


TEXT = "今天天氣很好，我們一起去公園散步吧。你看那邊的湖水多麼清澈，山上的樹也都綠了。"


def _say(tmp_path: Path, image: np.ndarray, *options: str, text: str = TEXT) -> tuple[Path, Path]:
    path = tmp_path / "face.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    video, timeline = tmp_path / "out.mp4", tmp_path / "out.json"
    done = subprocess.run([_cli(), "say", str(path), text, "--voice", "espeak", "--size", "512",
                           "--timeline", str(timeline), "-o", str(video), *options], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return video, timeline


#: Fixations the eyes hold for 0.7 s each (x, y degrees): a replayed timeline says where they look.
FIXATIONS = ((-15, 0), (0, 0), (15, 0), (0, 0), (-8, 3), (8, -3), (0, 0), (12, 0), (-12, 0), (0, 0), (5, 0), (-5, 0))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["open_mouth_obama.jpg", "woman_grid_brbk7n.jpg", "cm1.png"])
def test_the_video_s_irises_follow_the_timeline_s_gaze(tmp_path: Path, name: str, request) -> None:
    if name.endswith(".png"):  # a drawing, from the shared data when it is here
        image = cv2.cvtColor(cv2.imread(str(request.getfixturevalue("shared_faces") / name)), cv2.COLOR_BGR2RGB)
    else:
        image = _photo(name)
    _video, timeline = _say(tmp_path, image)
    written = json.loads(timeline.read_text(encoding="utf-8"))
    written["gaze"] = [{"time": 0.3 + 0.75 * i + hold, "x": x, "y": y}
                       for i, (x, y) in enumerate(FIXATIONS) for hold in (0.0, 0.7)]
    written["blinks"], written["head"] = [], []
    timeline.write_text(json.dumps(written), encoding="utf-8")
    video = tmp_path / "replayed.mp4"
    done = subprocess.run([_cli(), "say", str(tmp_path / "face.png"), "--from-timeline", str(timeline), "--voice",
                           "espeak", "--size", "512", "-o", str(video)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    measure = em.measure_video(video)
    correlation, spread = em.gaze_correlation(measure, em.eyes_direction(timeline, measure.times_s))
    assert correlation >= em.TARGET_GAZE_CORRELATION  # 0.92 on the Obama photo
    assert spread >= em.TARGET_SPREAD


LONG_TEXT = TEXT + "春天來了，花兒都開了，小鳥在樹上唱歌。我們在湖邊坐一會兒，聊聊天，喝一杯茶，然後再慢慢地走回家。"


@pytest.mark.slow
def test_in_ordinary_speech_the_eyes_look_around_and_blink_shut(tmp_path: Path) -> None:
    video, timeline = _say(tmp_path, _photo("woman_grid_brbk7n.jpg"), text=LONG_TEXT)
    measure = em.measure_video(video)
    direction = em.eyes_direction(timeline, measure.times_s)
    blinks = json.loads(timeline.read_text(encoding="utf-8"))["blinks"]
    correlation, spread = em.gaze_correlation(measure, direction, blinks)
    assert spread >= em.TARGET_SPREAD  # 0.035-0.045 of the eye's width over 27 s on the photos
    # Under the statistics the eyes rest on the camera most of the time (a 4 degree look away
    # moves the iris 0.03 eye widths, the landmark model's own noise is 0.011), so the correlation over
    # speech is lower than over the fixations above: 0.31-0.47 on these photos.
    assert correlation >= 0.3
    minima = em.blink_minima(measure, blinks)
    assert minima and max(minima) <= 0.85, minima  # the landmark model's floor on these photos: see above


@pytest.mark.slow
def test_look_holds_the_eyes_aside_and_gaze_off_keeps_them_still(tmp_path: Path) -> None:
    image = _photo("open_mouth_obama.jpg")
    video, timeline = _say(tmp_path, image, "--look", "15,0", "--no-blink")
    aside = em.measure_video(video)
    video, timeline = _say(tmp_path, image, "--gaze", "off", "--no-blink")
    still = em.measure_video(video)
    assert json.loads(timeline.read_text(encoding="utf-8")).get("gaze", []) == []
    assert np.nanmean(aside.iris_x) - np.nanmean(still.iris_x) >= 0.05
    # Off, the iris stays where the picture has it (the landmark model's own jitter aside).
    assert np.nanstd(np.nanmean(still.iris_x, axis=1)) < 0.02
