"""The whole chain from the outside: run the command, decode the MP4, measure the mouth in the frames."""

from __future__ import annotations

import json
import subprocess
import sys

import av
import cv2
import numpy as np
import pytest

from imagetalk.cli import main
from imagetalk.face.landmarks import find_faces

TEXT = "爸爸打馬，媽媽怕大馬。"


def decode(path):
    with av.open(str(path)) as container:
        video = container.streams.video[0]
        audio = container.streams.audio[0]
        assert len(container.streams.video) == 1 and len(container.streams.audio) == 1
        assert video.codec_context.name == "h264" and audio.codec_context.name == "aac"
        fps = float(video.average_rate)
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    with av.open(str(path)) as container:
        samples = sum(frame.samples for frame in container.decode(audio=0))
        rate = container.streams.audio[0].sample_rate
    return frames, fps, samples / rate


@pytest.fixture(scope="module")
def spoken(tmp_path_factory, astronaut_png):
    folder = tmp_path_factory.mktemp("say")
    video, timeline = folder / "astronaut.mp4", folder / "astronaut.json"
    code = main(["say", str(astronaut_png), TEXT, "-o", str(video), "--timeline", str(timeline), "--quiet",
                 "--seed", "1"])
    assert code == 0
    return video, json.loads(timeline.read_text(encoding="utf-8"))


def test_mp4_has_one_h264_and_one_aac_stream_of_equal_length(spoken):
    video, timeline = spoken
    frames, fps, audio_s = decode(video)
    assert fps == 30
    video_s = len(frames) / fps
    assert abs(video_s - audio_s) <= 1 / fps
    assert video_s >= timeline["duration"] - 1 / fps
    assert frames[0].shape == (512, 512, 3)


def test_timeline_json_lists_every_syllable(spoken):
    _, timeline = spoken
    syllables = timeline["syllables"]
    assert [s["text"] for s in syllables] == list("爸爸打馬媽媽怕大馬")
    for item in syllables:
        assert set(item) >= {"text", "spoken", "start", "end", "shapes"}
        assert 0 <= item["start"] < item["end"] <= timeline["duration"]
    starts = [s["start"] for s in syllables]
    assert starts == sorted(starts)
    assert syllables[0]["shapes"] == ["closed", "open"]
    assert syllables[2]["shapes"] == ["open"]


def mouth_measures(frame, reference):
    """Two outside measures of how open the mouth is in a frame.

    The inner-lip gap found by the landmark model on the frame itself, as a
    fraction of the mouth width; and the share of dark pixels in a box
    around the neutral mouth, reaching down to where an open jaw goes.
    """
    faces = find_faces(frame)
    assert faces, "the face is lost in a rendered frame"
    points = faces[0].points_px
    gap = np.linalg.norm(points[14] - points[13]) / np.linalg.norm(points[291] - points[61])
    x0, x1 = reference[61, 0], reference[291, 0]
    y0, y1 = reference[13, 1] - 4, reference[17, 1] + 0.5 * (reference[17, 1] - reference[0, 1])
    box = frame[int(y0):int(y1), int(x0):int(x1)]
    dark = float((cv2.cvtColor(box, cv2.COLOR_RGB2GRAY) < 70).mean())
    return gap, dark


def test_lips_open_for_a_and_close_for_b_and_m(spoken, astronaut):
    video, timeline = spoken
    frames, fps, _ = decode(video)
    reference = find_faces(astronaut)[0].points_px
    opened, closed = [], []
    for item in timeline["syllables"]:
        length = item["end"] - item["start"]
        # The final's shape is complete at c, 0.4 of the syllable after its onset; a lip closure is at the onset.
        opened.append(mouth_measures(frames[round((item["start"] + 0.4 * length) * fps)], reference))
        if item["shapes"][0] == "closed":
            closed.append(mouth_measures(frames[round(item["start"] * fps)], reference))
    open_gap, open_dark = np.median(opened, axis=0)
    closed_gap, closed_dark = np.median(closed, axis=0)
    assert open_gap > closed_gap + 0.1 and open_gap > 2 * closed_gap, (open_gap, closed_gap)
    assert open_dark > max(0.04, 4 * closed_dark), (open_dark, closed_dark)


def test_pixels_far_from_the_face_do_not_change(spoken, astronaut):
    video, _ = spoken
    frames, _, _ = decode(video)
    box = find_faces(astronaut)[0].box_px
    centre = np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
    yy, xx = np.mgrid[0:512, 0:512]
    far = np.hypot(xx - centre[0], yy - centre[1]) > 2.2 * max(box[2], box[3])
    assert far.mean() > 0.3
    source = astronaut.astype(np.int16)
    first = frames[0].astype(np.int16)
    for frame in frames[::10]:
        # Against the source only H.264's loss (4:2:0 chroma on a detailed photo); frame to frame, almost nothing.
        assert np.abs(frame.astype(np.int16) - source)[far].mean() < 4.0
        assert np.abs(frame.astype(np.int16) - first)[far].mean() < 1.0
    moving = np.abs(frames[len(frames) // 2].astype(np.int16) - source).max(axis=2)
    assert (moving[~far] > 30).any()


def test_frames_are_reproducible_for_a_seed(astronaut):
    import imagetalk
    from imagetalk.pipeline import FaceView, Settings, animate

    face = imagetalk.fit_face(astronaut)
    video = imagetalk.say(face, "你好", Settings(), seed=4)
    view = FaceView.of(face)  # another view of the same face: the frames are a function of the timeline alone
    other = animate(video.speech, Settings(), seed=5)
    for time_s in (0.3, 0.5, 0.9):
        assert np.array_equal(video.frame_at(time_s), view.frame(video.timeline, time_s))
    assert not np.array_equal(video.frame_at(0.5), view.frame(other, 0.5))


def test_python_api_says_in_a_few_lines(tmp_path, astronaut):
    import imagetalk

    video = imagetalk.say(astronaut, "你好")
    out = video.save(tmp_path / "hello.mp4")
    frames, _, audio_s = decode(out)
    assert len(frames) == video.n_frames and audio_s > 0.5


def test_a_video_clip_can_be_the_face(tmp_path, astronaut):
    from imagetalk.media.video import write_mp4

    clip = tmp_path / "clip.mp4"
    blank = np.full_like(astronaut, 255)
    write_mp4(clip, [blank] * 5 + [astronaut] * 10, 15, 15, np.zeros(16000, np.float32), 16000)
    out = tmp_path / "from_clip.mp4"
    assert main(["say", str(clip), "你好", "-o", str(out), "--quiet", "--size", "256"]) == 0
    frames, _, _ = decode(out)
    assert frames[0].shape == (256, 256, 3)
    # The first frames of the clip have no face: a frame with the face was chosen.
    assert frames[0].mean() < 200


@pytest.mark.slow
def test_demo_writes_demo_mp4(tmp_path):
    result = subprocess.run([sys.executable, "-m", "imagetalk.cli", "demo", "--quiet"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    frames, fps, audio_s = decode(tmp_path / "demo.mp4")
    assert abs(len(frames) / fps - audio_s) <= 1 / fps
    assert "Traceback" not in result.stderr and "XNNPACK" not in result.stderr
