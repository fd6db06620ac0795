"""The outside measurements of issue 16 (``tests/mouth_metrics.py``), on input whose answer is known."""

from __future__ import annotations

import math

import av
import mouth_metrics as mm
import numpy as np
import pytest

# --------------------------------------------------------------------------- geometry


def test_face_figures_divide_by_the_eye_distance() -> None:
    p = np.zeros((468, 2))
    p[mm.EYE_OUTER_CORNERS[0]] = (10, 50)
    p[mm.EYE_OUTER_CORNERS[1]] = (90, 50)  # 80 px apart
    p[mm.UPPER_INNER_LIP] = (50, 120)
    p[mm.LOWER_INNER_LIP] = (50, 128)
    p[mm.NOSE_TIP] = (50, 90)
    p[mm.CHIN] = (50, 170)
    gap, chin = mm.face_figures(p)
    assert gap == pytest.approx(0.1)
    assert chin == pytest.approx(1.0)
    # The same face twice as big reads the same.
    assert mm.face_figures(2 * p) == pytest.approx((gap, chin))


def test_face_figures_without_eye_distance_are_nan() -> None:
    gap, chin = mm.face_figures(np.zeros((468, 2)))
    assert math.isnan(gap) and math.isnan(chin)


@pytest.fixture(scope="module")
def astronaut() -> np.ndarray:
    skimage_data = pytest.importorskip("skimage.data")
    return np.ascontiguousarray(skimage_data.astronaut())


def _open_mouth(image: np.ndarray, drop_px: int) -> np.ndarray:
    """The photo with everything below the lips' meeting line moved down by ``drop_px``, the opening dark."""
    from imagetalk.face.landmarks import find_faces

    points = find_faces(image)[0].points_px
    left, right = points[list(mm.MOUTH_CORNERS), 0]
    x0, x1 = int(left) - 4, int(right) + 5
    seam = int(round((points[mm.UPPER_INNER_LIP, 1] + points[mm.LOWER_INNER_LIP, 1]) / 2))
    bottom = int(points[mm.CHIN, 1]) + 10
    out = image.copy()
    out[seam + drop_px:bottom + drop_px, x0:x1] = image[seam:bottom, x0:x1]
    # A dark oral opening, narrower towards the corners.
    width = x1 - x0
    for dx in range(width):
        depth = int(round(drop_px * math.sin(math.pi * (dx + 0.5) / width)))
        out[seam:seam + depth, x0 + dx] = (40, 12, 14)
    return out


def test_a_mouth_pasted_open_reads_a_larger_gap(astronaut: np.ndarray) -> None:
    neutral, _ = mm.measure_frame(astronaut)
    opened, _ = mm.measure_frame(_open_mouth(astronaut, 18))
    assert 0.0 < neutral < 0.3
    assert opened > neutral + 0.05


def test_no_face_reads_nan() -> None:
    gap, chin = mm.measure_frame(np.full((128, 128, 3), 200, np.uint8))
    assert math.isnan(gap) and math.isnan(chin)


# --------------------------------------------------------------------------- sound


def test_frame_envelope_is_rms_per_frame() -> None:
    rate, fps = 1000, 10.0
    t = np.arange(rate) / rate
    samples = np.where(t < 0.5, 0.0, 0.5 * np.sin(2 * np.pi * 50 * t))
    env = mm.frame_envelope(samples, rate, np.arange(10) / fps, fps)
    assert env[:5] == pytest.approx(np.zeros(5))
    assert env[5:] == pytest.approx(np.full(5, 0.5 / math.sqrt(2)), rel=1e-3)


@pytest.mark.parametrize("shift", [-4, -2, 0, 1, 3])
def test_correlation_finds_the_lag_of_a_shifted_copy(shift: int) -> None:
    rng = np.random.default_rng(16)
    envelope = np.convolve(rng.random(300), np.ones(5) / 5, mode="same")
    gap = np.roll(envelope, shift)  # the mouth |shift| frames after (or before) the sound
    corr, lag = mm.best_lag_correlation(gap, envelope, 30.0)
    assert corr == pytest.approx(1.0, abs=0.02)
    assert lag == pytest.approx(shift / 30.0)


def test_correlation_looks_only_within_150_ms() -> None:
    rng = np.random.default_rng(1)
    envelope = rng.random(300)
    gap = np.roll(envelope, 9)  # 300 ms late at 30 fps: outside the window
    corr, lag = mm.best_lag_correlation(gap, envelope, 30.0)
    assert corr < 0.3
    assert abs(lag) <= mm.MAX_LAG_S + 1e-9


def test_correlation_of_a_mouth_against_the_sound_is_negative_and_skips_nan() -> None:
    envelope = np.tile([0.0, 0.0, 1.0, 1.0, 1.0, 0.0], 30)
    gap = 0.2 - 0.1 * envelope
    gap[::7] = np.nan
    corr, _ = mm.best_lag_correlation(gap, envelope, 30.0, max_lag_s=0.0)
    assert corr == pytest.approx(-1.0)


def test_correlation_of_a_still_mouth_is_nan() -> None:
    corr, lag = mm.best_lag_correlation(np.full(50, 0.1), np.random.default_rng(0).random(50), 30.0)
    assert math.isnan(corr) and math.isnan(lag)


# --------------------------------------------------------------------------- syllables


@pytest.mark.parametrize(("spoken", "expected"), [
    ("ba1", ("b", "a")), ("pao4", ("p", "ao")), ("ma5", ("m", "a")), ("bian1", ("b", "ian")),
    ("zhang1", ("zh", "ang")), ("ya2", ("", "ia")), ("yan2", ("", "ian")), ("wo3", ("", "uo")),
    ("yu2", ("", "ü")), ("lv4", ("l", "ü")), ("an4", ("", "an")),
])
def test_split_pinyin(spoken: str, expected: tuple[str, str]) -> None:
    assert mm.split_pinyin(spoken) == expected


def test_a_finals_are_the_open_a() -> None:
    assert {"a", "ao", "ang", "ia"} <= mm.A_FINALS
    assert not {"ian", "üan", "e", "i", "ou"} & mm.A_FINALS


def _measure(gap: list[float], fps: float = 10.0) -> mm.VideoMeasure:
    g = np.asarray(gap, dtype=float)
    return mm.VideoMeasure(fps, np.arange(len(g)) / fps, g, 1.0 + g, np.zeros(len(g)))


def test_syllable_figures_read_onsets_and_widest_a() -> None:
    #            0     1     2     3     4     5     6     7     8     9
    m = _measure([0.1, 0.1, 0.02, 0.2, 0.3, 0.25, 0.04, 0.12, 0.1, 0.1])
    syllables = [
        {"spoken": "ba1", "start": 0.2, "end": 0.6},   # onset frame 2, a-final over frames 2-5
        {"spoken": "mi2", "start": 0.6, "end": 0.8},   # onset frame 6, not an a-final
        {"spoken": "da3", "start": 0.7, "end": 0.9},   # a-final over frames 7-8, no b/p/m
    ]
    figs = mm.syllable_figures(m, syllables)
    assert figs.bpm_gaps == pytest.approx([0.02, 0.04])
    assert figs.a_gaps == pytest.approx([0.3, 0.12])
    assert figs.a_jaws == pytest.approx([1.3, 1.12])


def test_report_marks_the_targets() -> None:
    m = _measure([0.1, 0.1, 0.02, 0.2, 0.3, 0.25, 0.04, 0.12, 0.1, 0.1])
    r = mm.report(m, [{"spoken": "ba1", "start": 0.2, "end": 0.6}])
    assert r.neutral_gap == pytest.approx(0.1)
    assert r.a_target == pytest.approx(0.2)
    assert r.passes == {"bpm": True, "a": True, "jaw": True, "corr": False}  # the envelope here is silent


# --------------------------------------------------------------------------- a written file


def _write_video(path, frames: list[np.ndarray], fps: int, tone: np.ndarray, rate: int) -> None:
    with av.open(str(path), "w") as out:
        video = out.add_stream("libx264", rate=fps)
        video.width, video.height = frames[0].shape[1], frames[0].shape[0]
        video.pix_fmt = "yuv420p"
        audio = out.add_stream("aac", rate=rate)
        for img in frames:
            for packet in video.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in video.encode():
            out.mux(packet)
        block = 1024
        for i in range(0, len(tone), block):
            chunk = np.ascontiguousarray(tone[i:i + block], dtype=np.float32).reshape(1, -1)
            frame = av.AudioFrame.from_ndarray(chunk, format="flt", layout="mono")
            frame.sample_rate = rate
            frame.pts = i
            for packet in audio.encode(frame):
                out.mux(packet)
        for packet in audio.encode():
            out.mux(packet)


def test_measure_video_reads_the_file(tmp_path, astronaut: np.ndarray) -> None:
    fps, rate = 10, 16000
    small = astronaut[::2, ::2].copy()
    opened = _open_mouth(small, 9)
    frames = [small, small, opened, opened, small, small, opened, opened, small, small]
    t = np.arange(rate) / rate  # one second of sound, loud where the mouth is open
    loud = np.repeat([0, 0, 1, 1, 0, 0, 1, 1, 0, 0], rate // fps).astype(float)
    tone = 0.5 * loud * np.sin(2 * np.pi * 440 * t)
    path = tmp_path / "talk.mp4"
    _write_video(path, frames, fps, tone, rate)

    m = mm.measure_video(path)
    assert m.fps == pytest.approx(fps)
    assert len(m.gap) == len(frames)
    assert np.isfinite(m.gap).all()
    assert m.jaw[0] == pytest.approx(1.0)
    assert m.neutral_gap == pytest.approx(m.gap[0])
    assert m.gap[[2, 3, 6, 7]].min() > m.gap[[0, 1, 4, 5, 8, 9]].max()
    assert m.envelope[[2, 3, 6, 7]].min() > 5 * m.envelope[[0, 4, 5, 8]].max()
    corr, lag = mm.best_lag_correlation(m.gap, m.envelope, m.fps)
    assert corr > 0.8
    assert abs(lag) <= 0.1 + 1e-9
