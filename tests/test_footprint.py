"""A one-shot process's memory (issue 21): ``imagetalk say`` drops each model once its step is done.

Dropping must change nothing: a model used again is loaded again and gives the same answer. The slow test
runs the real command line on the issue's long text and bounds the peak memory of its process tree.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imagetalk import footprint, pipeline
from imagetalk.files import return_freed_memory

_SENTENCE = "今天天氣很好，我們一起去公園散步。第{n}次說話的時候，大家都很開心。"  # as benchmarks/bench_long.py
_NEURAL_CHARS_PER_S = 4.67  # how fast the neural voice reads it
#: Issue 21's target for ``imagetalk say`` at 512 px, 30 fps, whatever the length.
_PEAK_MB = 500
_LIBRARY_FILES_MB = 140


@pytest.fixture(scope="module")
def neural_voice():
    from imagetalk.errors import VoiceError
    from imagetalk.speech import ensure_neural_weights

    try:
        ensure_neural_weights(quiet=True)
    except VoiceError as exc:
        pytest.skip(f"neural voice weights unavailable: {exc}")


def _rss_mb(pid: int, field: str = "VmRSS") -> float:
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith(f"{field}:"):
                    return int(line.split()[1]) / 1024
    except OSError:  # it has ended
        pass
    return 0.0


def _tree_rss_mb(pid: int, field: str = "VmRSS") -> float:
    """Resident memory of ``pid`` and all its descendants (the encoder, or any child, counts): all of it, or
    one part of it (``RssAnon``: what the processes allocated, without the mapped files of the libraries)."""
    total, todo = 0.0, [pid]
    while todo:
        current = todo.pop()
        total += _rss_mb(current, field)
        try:
            for task in os.listdir(f"/proc/{current}/task"):
                with open(f"/proc/{current}/task/{task}/children") as handle:
                    todo.extend(int(child) for child in handle.read().split())
        except OSError:
            continue
    return total


def test_return_freed_memory_changes_nothing_but_the_footprint():
    kept = np.arange(10.0)
    big = np.ones(20_000_000 // 8)  # 20 MB, freed before the trim
    del big
    return_freed_memory()
    assert np.array_equal(kept, np.arange(10.0))


def test_the_face_models_come_back_the_same_once_released(astronaut):
    from imagetalk.face import iris, landmarks

    first = pipeline.fit_face(astronaut)
    footprint.release_face_models()
    assert landmarks._models is None and iris._interpreter is None
    again = pipeline.fit_face(astronaut)
    assert np.array_equal(first.mask.vertices_px, again.mask.vertices_px)
    assert first.mask.irises == again.mask.irises


def test_the_voice_speaks_the_same_once_released(neural_voice):
    from imagetalk.speech import neural_model
    from imagetalk.text import g2pm

    text = "我們一起去公園散步。大家都很開心。"
    # Loaded afresh both times: a voice loaded before set_neural_threads (another test's) runs on other
    # threads, and XNNPACK's sums differ in the last bits with the thread count.
    footprint.release_speech_models()
    first = pipeline.speak(text, "neural")
    footprint.release_speech_models()
    assert neural_model._Engine._instance is None
    assert g2pm.polyphone_model.cache_info().currsize == 0
    again = pipeline.speak(text, "neural")
    assert np.array_equal(first.audio, again.audio)
    assert first.spans_s == again.spans_s


_FRAME_WITHOUT_SCIPY = """
import sys
import numpy as np
from imagetalk import pipeline
image = np.load(sys.argv[1])
speech = pipeline.speak_padded("你好。", "espeak")
settings = pipeline.Settings(voice="espeak", size=128)
video = pipeline.video_of(pipeline.fit_face(image), speech, pipeline.animate(speech, settings), settings)
frame = video.frame_at(0.3)
import numba.np.arraymath
print(frame.shape, "scipy.linalg" in sys.modules, numba.np.arraymath._HAVE_BLAS)
"""


def test_a_frame_is_drawn_without_loading_scipy_linalg(tmp_path, astronaut):
    # numba would import scipy.linalg (27 MB) for np.dot, which no kernel uses (render/_numba.py).
    image = tmp_path / "face.npy"
    np.save(image, astronaut)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(pipeline.__file__).parents[1]),
                                                          os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", _FRAME_WITHOUT_SCIPY, str(image)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[0] == "(128, 128, 3) False False", done.stdout


def _long_text(seconds: float) -> str:
    parts, total, n = [], 0, 1
    while total < seconds * _NEURAL_CHARS_PER_S:
        parts.append(_SENTENCE.format(n=n))
        total += len(parts[-1])
        n += 1
    return "".join(parts)


@pytest.mark.slow
def test_saying_the_issues_long_text_stays_under_the_memory_target(tmp_path, astronaut_png, neural_voice):
    # The issue's 222 s text, at the benchmark's 512 px, with the default (neural) voice drawn beside the
    # voice; at 15 fps, half the benchmark's frames (the peak is the voice's and the drawing's models, not the
    # frames). Before the models were dropped after their steps, the peak was 511-515 MB at 60 s, 30 fps.
    text = tmp_path / "long.txt"
    text.write_text(_long_text(222), encoding="utf-8")
    out = tmp_path / "long.mp4"
    env = {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3",
           "PYTHONPATH": os.pathsep.join([str(Path(pipeline.__file__).parents[1]), os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen([sys.executable, "-m", "imagetalk.cli", "say", str(astronaut_png), "--text-file",
                                str(text), "--size", "512", "--fps", "15", "-o", str(out), "--quiet"],
                               stderr=subprocess.PIPE, text=True, env=env)
    peak, done = [0.0, 0.0], threading.Event()

    def sample() -> None:  # ten times a second, as benchmarks/bench_long.py does
        while not done.is_set():
            peak[0] = max(peak[0], _tree_rss_mb(process.pid))
            peak[1] = max(peak[1], _tree_rss_mb(process.pid, "RssAnon"))
            time.sleep(0.1)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    _, errors = process.communicate(timeout=900)
    done.set()
    sampler.join()
    assert process.returncode == 0, errors
    assert "s of speech" in errors and out.stat().st_size > 0
    print(f"peak {peak[0]:.0f} MB, of it allocated {peak[1]:.0f} MB")
    # The libraries' mapped files count in the resident memory as the kernel has cached them: right after
    # pip has written them (a fresh install, as in CI) they are mapped in large folios and count about 100 MB
    # more than once the cache has turned over (562 against 461 MB for the same 60 s job, the same packages,
    # two virtual environments). So what is bounded is what the job itself allocates: the 500 MB target less
    # the 140 MB that the libraries' files take when cached in base pages (RssFile, measured here).
    assert peak[1] <= _PEAK_MB - _LIBRARY_FILES_MB, f"peak {peak[0]:.0f} MB, of it allocated {peak[1]:.0f} MB"
