"""Framing (``--frame face|bust|full``), through the real command line.

The picture is a "full-length portrait": the astronaut pasted into the top of a 970 x 2204 canvas, so
the face lies in the top eighth and is about a twentieth of the image's height. The face detector does not
find a face that small, so the mask is placed with ``--box`` (the astronaut's face box, moved with her).
"""

from __future__ import annotations

import json

import av
import cv2
import numpy as np
import pytest
import skimage.data

from imagetalk import pipeline
from imagetalk.cli import main
from imagetalk.errors import TimelineFileError
from imagetalk.view import FaceView, default_framing, frame_box

_LEFT = 229  # where the astronaut's 512 x 512 picture starts on the canvas
_BOX = f"{_LEFT + 181},67,93,107"
_FACE_H = 107.0  # about the fitted face oval's height, for the shares below


def _frames(path) -> np.ndarray:
    with av.open(str(path)) as container:
        return np.stack([frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)])


@pytest.fixture(scope="module")
def portrait(tmp_path_factory):
    folder = tmp_path_factory.mktemp("framing")
    rng = np.random.default_rng(0)
    canvas = rng.integers(30, 90, (2204, 970, 3)).astype(np.uint8)  # a textured wall: shifts would show
    canvas[:512, _LEFT:_LEFT + 512] = skimage.data.astronaut()
    path = folder / "portrait.png"
    cv2.imwrite(str(path), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR))
    return folder, path, canvas


def _say(portrait, name, *extra, text="你好"):
    folder, path, _ = portrait
    out = folder / f"{name}.mp4"
    code = main(["say", str(path), text, "--box", _BOX, "--voice", "espeak", "--size", "128", "-o", str(out),
                 "--quiet", *extra])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def bust(portrait):
    folder = portrait[0]
    out = _say(portrait, "bust", "--timeline", str(folder / "bust.json"))
    return out, json.loads((folder / "bust.json").read_text(encoding="utf-8"))


def _crop_h(timeline: dict) -> int:
    return timeline["crop"][3] - timeline["crop"][1]


def test_default_frames_a_full_length_portrait_as_a_bust(portrait, bust, capsys):
    out, timeline = bust
    frames = _frames(out)
    height, width = frames.shape[1:3]
    assert (width, height) == (102, 128)  # 4:5, the long side --size
    full = _frames(_say(portrait, "full", "--frame", "full"))
    assert full.shape[1:3] == (128, 56)
    assert "framed full" in capsys.readouterr().err
    x0, y0, x1, y1 = timeline["crop"]
    # The frame shows the crop: the first frame (the face at rest) is the crop, resized (H.264 and the
    # textured wall leave a few levels of error), and not the crop 40 pixels off.
    def error(dx: int, dy: int) -> float:
        expected = cv2.resize(portrait[2][y0 + dy:y1 + dy, x0 + dx:x1 + dx], (width, height),
                              interpolation=cv2.INTER_AREA)
        return float(np.abs(frames[0].astype(int) - expected).mean())

    assert error(0, 0) < 6 and error(0, 0) < 0.6 * min(error(40, 0), error(0, 40))
    # The face fills a much larger share of the frame than in the whole picture.
    assert _FACE_H / _crop_h(timeline) > 5 * _FACE_H / 2204


def test_face_is_tighter_than_bust(portrait, bust, capsys):
    folder = portrait[0]
    frames = _frames(_say(portrait, "face", "--frame", "face", "--timeline", str(folder / "face.json")))
    assert frames.shape[1:3] == (128, 128)  # 1:1
    assert "framed face" in capsys.readouterr().err
    face = json.loads((folder / "face.json").read_text(encoding="utf-8"))
    assert _crop_h(face) < 0.7 * _crop_h(bust[1])


def test_from_timeline_gives_the_same_frames(portrait, bust):
    out, _ = bust
    again = _say(portrait, "again", "--from-timeline", str(portrait[0] / "bust.json"), text=None)
    np.testing.assert_array_equal(_frames(again), _frames(out))


def test_a_timeline_without_a_crop_shows_the_whole_image(portrait, bust):
    folder = portrait[0]
    old = dict(bust[1])
    del old["crop"]
    (folder / "old.json").write_text(json.dumps(old), encoding="utf-8")
    frames = _frames(_say(portrait, "old", "--from-timeline", str(folder / "old.json"), text=None))
    assert frames.shape[1:3] == (128, 56)


@pytest.mark.parametrize("crop", [[0, 0, 10], [0, 0, 10.5, 10], [5, 5, 5, 10], "all"])
def test_a_bad_crop_in_a_timeline_is_named(portrait, bust, crop):
    folder = portrait[0]
    (folder / "bad.json").write_text(json.dumps({**bust[1], "crop": crop}), encoding="utf-8")
    with pytest.raises(TimelineFileError, match="'crop'"):
        pipeline.load_timeline(folder / "bad.json")


def test_a_crop_outside_the_picture_is_refused(portrait, bust, capsys):
    folder = portrait[0]
    (folder / "wide.json").write_text(json.dumps({**bust[1], "crop": [0, 0, 4000, 100]}), encoding="utf-8")
    code = main(["say", str(portrait[1]), "--box", _BOX, "--from-timeline", str(folder / "wide.json"),
                 "-o", str(folder / "wide.mp4"), "--quiet"])
    err = capsys.readouterr().err
    assert code == TimelineFileError.exit_code
    assert "does not lie inside" in err and len(err.strip().splitlines()) == 1


def test_the_crop_stays_while_the_head_moves(portrait):
    frames = _frames(_say(portrait, "head", "--head", "2", "--frame", "face", text="你好，我们今天去哪里？"))
    # The face moves: the frames differ near the face ...
    centre = frames[:, 40:90, 40:90].astype(int)
    assert np.abs(centre - centre[0]).max() > 20
    # ... but a patch of the picture outside the guard ring (the top left corner) stays where it was.
    patch = frames[:, :12, :12].astype(int)
    assert np.abs(patch - patch[0]).mean(axis=(1, 2, 3)).max() < 2


def test_a_bad_frame_is_one_line_and_exit_2(portrait, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["say", str(portrait[1]), "你好", "--frame", "torso", "-o", str(portrait[0] / "x.mp4")])
    err = capsys.readouterr().err
    assert stop.value.code == 2
    assert "--frame" in err and len(err.strip().splitlines()) == 1


def test_the_cropped_view_draws_what_the_whole_view_draws(portrait, bust):
    face = pipeline.fit_face(portrait[2], box_px=(_LEFT + 181, 67, 93, 107))
    assert default_framing(face) == "bust" and list(frame_box(face)) == bust[1]["crop"]
    x0, y0, x1, y1 = frame_box(face, "face")
    assert (x1 - x0) % 2 == 0 and (y1 - y0) % 2 == 0 and x1 - x0 == y1 - y0
    whole, cropped = FaceView.of(face, size=2204), FaceView.of(face, crop_px=(x0, y0, x1, y1))  # both unscaled
    assert cropped.size_px == (x1 - x0, y1 - y0)
    timeline = pipeline.idle_timeline(2.0, pipeline.Settings(life=pipeline.LifeSettings(head=2.0)))
    for time_s in (0.0, 0.7, 1.3):
        vertices = whole.pose(timeline, time_s)
        expected = whole.render(vertices)[y0:y1, x0:x1].astype(int)
        assert np.abs(cropped.render(vertices).astype(int) - expected).max() <= 2
