"""The voice, the drawing and the encoding at once (issue #21): the same video as ``say(...).save()``, bit for
bit, with sound and picture ending together at every length.

The default (neural) voice is the one that speaks clause by clause, so it is the one tested.
"""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imagetalk import pipeline, streamed
from imagetalk.errors import OutputError

_TEXT = "今天天氣很好，我們一起去公園散步。大家都很開心！回家以後，我們一起吃飯，然後看書。"


@pytest.fixture(scope="module")
def face(astronaut):
    return pipeline.fit_face(astronaut, "the astronaut")


def _decoded(path: Path) -> tuple[np.ndarray, np.ndarray]:
    import av

    with av.open(str(path)) as container:
        frames = np.stack([f.to_ndarray(format="rgb24") for f in container.decode(video=0)])
    with av.open(str(path)) as container:
        sound = np.concatenate([f.to_ndarray().ravel() for f in container.decode(audio=0)])
    return frames, sound


def _ends(path: Path) -> tuple[float, float, float]:
    """Where the picture and the sound end (s, from their packets), and one frame's length."""
    import av

    with av.open(str(path)) as container:
        video, audio = container.streams.video[0], container.streams.audio[0]
        fps = float(video.average_rate)
        frames = sum(1 for p in container.demux(video) if p.size)
    with av.open(str(path)) as container:
        audio = container.streams.audio[0]
        sound_end = max(p.pts + p.duration for p in container.demux(audio) if p.size) * audio.time_base
    return frames / fps, float(sound_end), 1 / fps


def _same_video(streamed_video: pipeline.Video, said: pipeline.Video, streamed_path: Path, said_path: Path) -> None:
    assert np.array_equal(np.asarray(streamed_video.speech.audio), np.asarray(said.speech.audio))
    assert streamed_video.speech.spans_s == said.speech.spans_s
    assert streamed_video.timeline == said.timeline
    ours, theirs = _decoded(streamed_path), _decoded(said_path)
    assert ours[0].shape == theirs[0].shape
    assert np.array_equal(ours[0], theirs[0]), "a frame differs"
    assert np.array_equal(ours[1], theirs[1]), "the sound differs"


def test_the_streamed_video_is_says_bit_for_bit(tmp_path, face):
    settings = pipeline.Settings(size=128, fps=15)
    said = pipeline.say(face, _TEXT, settings, seed=5)
    said.save(tmp_path / "said.mp4")
    video = streamed.save_said(face, _TEXT, tmp_path / "streamed.mp4", settings, seed=5)
    assert video.speech.duration_s > 6  # several clauses: frames were drawn before the voice had finished
    _same_video(video, said, tmp_path / "streamed.mp4", tmp_path / "said.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["said.mp4", "streamed.mp4"]


def test_a_clause_that_reaches_back_into_drawn_frames_redraws_the_same_video(tmp_path, face, caplog):
    settings = pipeline.Settings(size=96, fps=10)
    said = pipeline.say(face, _TEXT, settings, seed=1)
    said.save(tmp_path / "said.mp4")
    # Drawn up to the very end of the speech so far, the next clause changes frames already drawn.
    with caplog.at_level(logging.INFO, logger="imagetalk.streamed"):
        video = streamed.save_said(face, _TEXT, tmp_path / "redrawn.mp4", settings, seed=1, settled_s=0.0)
    assert any("drawing the video again" in record.getMessage() for record in caplog.records)
    _same_video(video, said, tmp_path / "redrawn.mp4", tmp_path / "said.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["redrawn.mp4", "said.mp4"]


def test_a_missing_folder_is_refused_before_the_voice_starts(tmp_path, face):
    threads = threading.active_count()
    with pytest.raises(OutputError, match="folder"):
        streamed.save_said(face, _TEXT, tmp_path / "nowhere" / "out.mp4", pipeline.Settings(size=96))
    assert threading.active_count() == threads
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text", ["好。", "我們一起去公園散步。", _TEXT + _TEXT])
def test_sound_and_picture_end_within_a_frame_at_every_length(tmp_path, astronaut_png, text):
    out = tmp_path / "out.mp4"
    done = subprocess.run([sys.executable, "-m", "imagetalk.cli", "say", str(astronaut_png), text, "-o", str(out),
                           "--size", "96", "--fps", "25", "--quiet"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    picture_s, sound_s, frame_s = _ends(out)
    assert abs(picture_s - sound_s) < frame_s, (picture_s, sound_s)
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]


def test_stopping_while_the_voice_still_speaks_leaves_nothing(tmp_path, astronaut_png):
    out = tmp_path / "out.mp4"
    process = subprocess.Popen([sys.executable, "-m", "imagetalk.cli", "say", str(astronaut_png), _TEXT * 6, "-o",
                                str(out), "--size", "96", "--quiet"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        parts = list(tmp_path.glob(".out.*.part.mp4"))
        if parts and parts[0].stat().st_size > 0:  # frames are being written while the voice goes on
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    assert err.strip().splitlines() == ["imagetalk: interrupted; no output was written"], err
    assert list(tmp_path.iterdir()) == []
