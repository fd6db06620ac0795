"""Long jobs (issue #9): the sound track lives in a nameless file, memory does not grow with the length of the
speech, and the written MP4 keeps sound and picture in sync to the end.

The fast tests use the espeak voice (minutes of speech in about a second); the end-to-end ones are ``slow``.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from imagetalk import pipeline
from imagetalk.files import SampleSpool, release_pages
from imagetalk.media.video import frame_count, write_mp4
from imagetalk.speech import get_voice, join_speech, speak_clauses, speak_into
from imagetalk.text.syllables import to_items

_SENTENCE = "今天天氣很好，我們一起去公園散步。第{n}次說話的時候，大家都很開心！"
_ESPEAK_CHARS_PER_S = 2.9  # about how fast the espeak voice reads this text


def _text(minutes: float) -> str:
    """Text the espeak voice speaks for about ``minutes`` minutes, not one phrase over and over."""
    parts, total, n = [], 0, 1
    while total < minutes * 60 * _ESPEAK_CHARS_PER_S:
        parts.append(_SENTENCE.format(n=n))
        total += len(parts[-1])
        n += 1
    return "".join(parts)


def _rss_file_kb() -> int:
    """Resident pages of file mappings in this process (Linux)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("RssFile:"):
                return int(line.split()[1])
    raise AssertionError("no RssFile in /proc/self/status")


# ---------------------------------------------------------------------------- the spool


def test_spool_keeps_samples_in_a_file_that_has_no_name(tmp_path):
    rng = np.random.default_rng(1)
    pieces = [rng.uniform(-1, 1, n).astype(np.float32) for n in (0, 5, 1000, 3)]
    with SampleSpool(tmp_path) as spool:
        for piece in pieces:
            spool.append(piece)
        spool.append(np.ones(2, np.float64))  # converted
        assert list(tmp_path.iterdir()) == []  # never a name, so nothing can be left behind
        track = spool.samples()
    assert len(track) == 1010 and track.dtype == np.float32 and not track.flags.writeable
    assert np.array_equal(track, np.concatenate([*pieces, np.ones(2, np.float32)]))
    release_pages(track, len(track))  # the data stays readable: it comes back from the file
    assert np.array_equal(track[1008:], [1.0, 1.0])
    with SampleSpool(tmp_path) as empty:
        assert len(empty.samples()) == 0


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_release_pages_gives_back_what_was_read():
    with SampleSpool() as spool:
        for _ in range(16):
            spool.append(np.full(131072, 0.5, np.float32))  # 16 x 512 kB
        track = spool.samples()
    before = _rss_file_kb()
    assert float(track[len(track) // 2 :].sum()) == 0.5 * len(track) / 2  # read the second half through a view
    touched = _rss_file_kb() - before
    release_pages(track[len(track) // 2 :], len(track) // 2)
    released = _rss_file_kb() - before
    assert touched > 3000 and released < 500, (touched, released)
    assert float(track[-1]) == 0.5


# ---------------------------------------------------------------------------- the same speech, not in memory


# espeak's audio depends on what the process has spoken before (the same text twice in a row can differ by a
# few samples), so the in-memory and the spooled path are compared in fresh processes saying the same things.
_DIGEST = """
import hashlib, sys
import numpy as np
from imagetalk import pipeline
from imagetalk.animate.export import timeline_to_json
digest = hashlib.sha256()
mode, voice = sys.argv[1:3]
for text, rate in (("……你好，世界。我們一起去銀行吧！再見。", 1.0), ("今天天氣很好。大家都很開心！", 1.3)):
    if mode == "memory":
        speech = pipeline.pad_speech(pipeline.speak(text, voice, rate))
    else:
        speech = pipeline.speak_padded(text, voice, rate)
        assert not speech.audio.flags.writeable
    assert speech.voice == voice
    settings = pipeline.Settings(voice=voice, rate=rate, emotions=(("happy", 0.5), ("sad", 0.4)))
    timeline = pipeline.animate(speech, settings, 5)
    digest.update(np.asarray(speech.audio, np.float32).tobytes())
    digest.update(repr((speech.spans_s, speech.items, speech.sample_rate, speech.voice)).encode())
    digest.update(repr(timeline).encode())
print(digest.hexdigest())
"""


@pytest.mark.parametrize("voice", ["espeak", "neural"])
def test_speak_padded_is_pad_speech_of_speak_and_gives_the_same_timeline(voice):
    if voice == "neural":
        from imagetalk.speech.neural import neural_weights_path

        if not neural_weights_path().is_file():
            pytest.skip("the neural voice's models are not in the cache (imagetalk setup fetches them)")

    def digest(mode: str) -> str:
        done = subprocess.run([sys.executable, "-c", _DIGEST, mode, voice], capture_output=True, text=True,
                              timeout=180)
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    # Same samples, same spans to the last bit (blinks and head motion follow from them), same timeline.
    assert digest("spool") == digest("memory")


@pytest.fixture(scope="module")
def pool_voice(tmp_path_factory):
    from imagetalk.speech import build_pool

    folder = tmp_path_factory.mktemp("pool")
    build_pool(folder, get_voice("espeak"), syllables=["jin1", "tian1", "hao3", "ni2", "ni3", "hen2", "hen3"])
    return get_voice(f"pool:{folder}")


def test_speak_into_writes_what_speak_returns(pool_voice, caplog):
    items = to_items("……今天很好，你好。今天，你很好！")
    chunks: list[np.ndarray] = []
    with caplog.at_level(logging.WARNING):
        joined = speak_into(pool_voice, items, 1.2, chunks.append)
    assert len([r for r in caplog.records if "lacks" in r.getMessage()]) == 0
    whole = pool_voice.speak(items, 1.2)
    assert len(chunks) == 4  # the leading pause, then clause by clause
    assert np.array_equal(np.concatenate(chunks), whole.audio) and joined.n_samples == len(whole.audio)
    assert joined.spans_s == whole.spans_s and joined.items == whole.items


def test_speak_into_names_missing_syllables_once(pool_voice, caplog):
    items = to_items("我們今天很好。我們今天很好。我們很好。")
    with caplog.at_level(logging.WARNING):
        speak_into(pool_voice, items, 1.0, lambda _samples: None)
    assert len([r for r in caplog.records if "lacks" in r.getMessage()]) == 1


def test_voices_without_speak_into_join_their_clauses():
    class Plain:  # a voice with only speak(): silence of one sample per syllable
        name, sample_rate, licence = "plain", 1000, "none"

        def speak(self, items, rate=1.0):
            from imagetalk.types import Speech

            return Speech(np.zeros(len(items) * 7, np.float32), 1000, tuple(items),
                          tuple((k * 0.007, k * 0.007 + 0.007) for k in range(len(items))), "plain")

    items = to_items("你好，世界。")
    chunks: list[np.ndarray] = []
    joined = speak_into(Plain(), items, 1.0, chunks.append)
    expected = join_speech(speak_clauses(Plain(), items))
    assert joined.spans_s == expected.spans_s and joined.n_samples == len(expected.audio) == len(items) * 7


def test_memory_per_extra_minute_of_speech_is_small():
    """tracemalloc peak of speaking to the spool: 6 minutes cost little more than 2 (the audio grows by 21 MB)."""
    pipeline.speak_padded("你好。", "espeak")  # load the voice outside the measurement

    def peak_mb(minutes: float) -> tuple[float, float]:
        text = _text(minutes)
        tracemalloc.start()
        try:
            speech = pipeline.speak_padded(text, "espeak")
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        return peak / 2**20, len(speech.audio) * 4 / 2**20

    short_peak, short_audio = peak_mb(2)
    long_peak, long_audio = peak_mb(6)
    print(f"speak_padded peak: {short_peak:.1f} MB for {short_audio:.1f} MB of audio, "
          f"{long_peak:.1f} MB for {long_audio:.1f} MB")
    assert long_audio - short_audio > 15  # the texts really differ by about 4 minutes
    # What grows is the timing (a few hundred bytes a syllable), not the samples.
    assert long_peak - short_peak < 0.1 * (long_audio - short_audio)
    assert long_peak < 0.25 * long_audio


# ---------------------------------------------------------------------------- end to end


def _stream_ends(path: Path) -> tuple[int, float, float, np.ndarray, int]:
    """Decoded video frames, video and audio end times (packets), the decoded audio and its rate."""
    import av

    with av.open(str(path)) as container:
        video, audio = container.streams.video[0], container.streams.audio[0]
        fps = float(video.average_rate)
        audio_end = max(p.pts + p.duration for p in container.demux(audio) if p.size)
        audio_s = float(audio_end * audio.time_base)
    with av.open(str(path)) as container:
        frames = sum(1 for _ in container.decode(container.streams.video[0]))
    with av.open(str(path)) as container:
        stream = container.streams.audio[0]
        decoded = np.concatenate([f.to_ndarray().ravel() for f in container.decode(stream)])
        rate = stream.rate
    return frames, frames / fps, audio_s, decoded, rate


def _envelope(audio: np.ndarray, rate: int, hop_s: float = 0.002) -> np.ndarray:
    hop = int(rate * hop_s)
    n = len(audio) // hop
    return np.sqrt((audio[: n * hop].astype(np.float64).reshape(n, hop) ** 2).mean(axis=1))


@pytest.mark.slow
def test_a_few_minutes_stay_in_sync_to_the_end(tmp_path, astronaut):
    fps = 30
    video = pipeline.say(astronaut, _text(3), pipeline.Settings(voice="espeak", size=128, fps=fps), seed=2)
    out = video.save(tmp_path / "long.mp4")
    speech = video.speech
    frames, video_s, audio_s, decoded, rate = _stream_ends(out)
    assert frames == video.n_frames == frame_count(speech.duration_s, fps)
    assert speech.duration_s > 150
    assert abs(video_s - audio_s) < 1 / fps, (video_s, audio_s)
    assert abs(len(decoded) - round(audio_s * rate)) <= 1024  # decoding rounds up to a whole AAC frame
    # The sound itself has not drifted: the loudness envelope of the last 20 s lines up with the speech's.
    tail = 20 * rate
    end = len(speech.audio)  # the speech's end; the video's sound goes on in silence to the last frame
    assert len(decoded) >= end
    ours = _envelope(np.asarray(speech.audio[end - tail : end]), rate)
    theirs = _envelope(decoded[end - tail : end], rate)
    lags = range(-50, 51)  # +-100 ms in 2 ms steps
    scores = [float(np.dot(ours[max(0, -k) : len(ours) - max(0, k)], theirs[max(0, k) : len(theirs) - max(0, -k)]))
              for k in lags]
    lag_s = lags[int(np.argmax(scores))] * 0.002
    assert abs(lag_s) < 1 / fps, lag_s
    # The last syllable ends inside the video, before the closing silence.
    assert video.timeline.syllables[-1].end_s < video_s


def _render_command(tmp_path: Path, image: Path) -> tuple[list[str], Path]:
    text = tmp_path / "long.txt"
    text.write_text(_text(2), encoding="utf-8")
    out = tmp_path / "long.mp4"
    return ([sys.executable, "-m", "imagetalk.cli", "say", str(image), "--text-file", str(text), "-o", str(out),
             "--voice", "espeak", "--size", "256", "--quiet"], out)


def _wait_until_rendering(folder: Path, process: subprocess.Popen, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        parts = list(folder.glob(".long.*.part.mp4"))
        if parts and parts[0].stat().st_size > 0:
            time.sleep(1.0)
            return
        time.sleep(0.05)
    raise AssertionError("rendering never started")


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_stopping_a_render_leaves_no_output_and_no_sound_track(tmp_path, astronaut_png, how):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    command, out = _render_command(tmp_path, astronaut_png)
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, env={**os.environ, "TMPDIR": str(scratch)})
    _wait_until_rendering(tmp_path, process)
    process.send_signal(getattr(signal, how))
    _, err = process.communicate(timeout=60)
    assert not out.exists()
    # The sound track's file never had a name (jieba, the word splitter, keeps its own cache there).
    assert [p.name for p in scratch.iterdir() if p.name != "jieba.cache"] == []
    if how == "SIGTERM":
        assert process.returncode == 130, err
        assert err.strip().splitlines() == ["imagetalk: interrupted; no output was written"], err
        assert sorted(p.name for p in tmp_path.iterdir()) == ["long.txt", "tmp"]
    else:  # cannot be caught: the temporary MP4 stays until a later write there finds it a day old
        assert process.returncode == -signal.SIGKILL
        assert all(p.name.endswith(".part.mp4") for p in tmp_path.glob(".long.*"))


def test_write_mp4_reads_a_mapped_track_to_the_end(tmp_path):
    rate, fps = 16000, 10
    with SampleSpool() as spool:
        for k in range(30):
            spool.append(np.sin(np.arange(1600) * 0.05 * (k + 1)).astype(np.float32) * 0.5)
        track = spool.samples()
    frames = [np.full((32, 32, 3), k * 8, np.uint8) for k in range(30)]
    out = write_mp4(tmp_path / "t.mp4", iter(frames), 30, fps, track, rate)
    frames_read, video_s, audio_s, decoded, _ = _stream_ends(out)
    assert frames_read == 30 and video_s == pytest.approx(3.0) and audio_s == pytest.approx(3.0)
    assert np.array_equal(track[:10], np.sin(np.arange(10) * 0.05).astype(np.float32) * 0.5)  # still readable
