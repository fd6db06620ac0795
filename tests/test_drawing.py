"""Frames drawn on several threads at once (issue #21): the same frames, in the same order, as drawn one by one;
an error raised in its frame's place; no thread left behind."""

from __future__ import annotations

import itertools
import os
import threading

import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.drawing import MOST_DRAWING_THREADS, draw_frames, drawing_threads

_TEXT = "今天天氣很好，我們一起去公園散步。"


@pytest.fixture(scope="module")
def video(astronaut):
    face = pipeline.fit_face(astronaut, "the astronaut")
    return pipeline.say(face, _TEXT, pipeline.Settings(voice="espeak", size=160, fps=12), seed=3)


def _drawing_threads_alive() -> list[str]:
    return [thread.name for thread in threading.enumerate() if thread.name.startswith("imagetalk-draw")]


@pytest.mark.parametrize("threads", [2, 3])
def test_frames_drawn_at_once_are_the_frames_drawn_one_by_one(video, threads):
    times = [index / video.fps for index in range(video.n_frames)]
    one_by_one = [video.view.frame(video.timeline, t) for t in times]
    at_once = list(draw_frames(video.view, video.timeline, times, threads))
    assert len(at_once) == len(one_by_one) > 20
    different = [index for index, (a, b) in enumerate(zip(at_once, one_by_one, strict=True))
                 if not np.array_equal(a, b)]
    assert not different, f"frames {different[:5]} differ"
    # The frames move (a test of order needs frames that differ from each other).
    assert sum(not np.array_equal(a, b) for a, b in itertools.pairwise(at_once)) > len(at_once) // 2
    assert not _drawing_threads_alive()


def test_the_video_writer_gets_the_same_frames_as_before(video, tmp_path):
    # Video.frames is what save() encodes: drawn at once by default on a machine with more than one core.
    times = [index / video.fps for index in range(video.n_frames)]
    frames = list(video.frames())
    assert all(np.array_equal(a, video.view.frame(video.timeline, t)) for a, t in zip(frames, times, strict=True))


def test_an_error_in_a_frame_is_raised_in_its_place_and_the_threads_stop(video):
    times = [0.0, 0.1, 0.2, float("nan"), 0.4, 0.5, 0.6]
    got = []
    with pytest.raises(ValueError, match="NaN"):  # a time that is no time (the head curve cannot index it)
        for frame in draw_frames(video.view, video.timeline, times, 2):
            got.append(frame)
    assert len(got) == 3  # the frames before the bad one, in order
    assert np.array_equal(got[2], video.view.frame(video.timeline, 0.2))
    assert not _drawing_threads_alive()


def test_closing_early_stops_the_threads(video):
    frames = draw_frames(video.view, video.timeline, [index / video.fps for index in range(video.n_frames)], 2)
    next(frames)
    frames.close()
    assert not _drawing_threads_alive()


def test_one_thread_starts_none(video):
    before = threading.active_count()
    frames = draw_frames(video.view, video.timeline, [0.0, 0.5], 1)
    next(frames)
    assert threading.active_count() == before
    frames.close()


def test_the_default_is_the_cores_this_process_may_use_at_most_four(monkeypatch):
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    cores = len(os.sched_getaffinity(0))
    assert drawing_threads() == max(1, min(MOST_DRAWING_THREADS, cores))
    # A batch worker, given one core, draws on one thread; a limit that is no number is ignored.
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    assert drawing_threads() == 1
    monkeypatch.setenv("OMP_NUM_THREADS", "many")
    assert drawing_threads() == max(1, min(MOST_DRAWING_THREADS, cores))
