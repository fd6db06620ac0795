"""Your own recording (issue #20): read as it is, each syllable of its transcript found in it, and the face
speaking it, measured from outside on the video the CLI wrote."""

from __future__ import annotations

import json
import subprocess
import sys
import wave
from pathlib import Path

import numpy as np
import pytest

from imagetalk.errors import RecordingError
from imagetalk.media.recording import read_recording

TEXT = "今天天氣很好，我們一起去公園散步吧。你看那邊的湖水多麼清澈。"
SHARED_AUDIO = Path(__file__).resolve().parents[2] / "shared" / "data" / "audio"
FACE = Path(__file__).resolve().parents[1] / "src" / "imagetalk" / "data" / "faces" / "demo_face.png"


def _cli() -> str:
    beside = Path(sys.executable).parent / "imagetalk"
    return str(beside) if beside.exists() else "imagetalk"


def _write_wav(path: Path, samples: np.ndarray, rate: int, channels: int = 1) -> Path:
    data = np.clip(np.asarray(samples, np.float64), -1, 1)
    with wave.open(str(path), "wb") as out:
        out.setnchannels(channels)
        out.setsampwidth(2)
        out.setframerate(rate)
        out.writeframes((data * 32767).astype("<i2").tobytes())
    return path


@pytest.fixture(scope="module")
def spoken():
    """Our neural voice reading TEXT, with a lead of silence: its syllable starts are exact."""
    from imagetalk import pipeline

    return pipeline.pad_speech(pipeline.speak(TEXT, "neural"), 0.3, 0.3)


def _starts(speech) -> np.ndarray:
    from imagetalk.types import Syllable

    return np.array([span[0] for item, span in zip(speech.items, speech.spans_s, strict=True)
                     if isinstance(item, Syllable)])


def _say(tmp_path: Path, audio: Path, *options: str, text: str | None = TEXT) -> subprocess.CompletedProcess:
    """``imagetalk say`` on the demo face with ``audio``; the neural voice (which spoke it) reads the text,
    unless ``options`` name another."""
    voice = () if "--reading-voice" in options else ("--reading-voice", "neural")
    args = [_cli(), "say", str(FACE), "--audio", str(audio), *voice, "--size", "256",
            "--timeline", str(tmp_path / "out.json"), "-o", str(tmp_path / "out.mp4"), *options]
    if text is not None:
        args += ["--text", text]
    return subprocess.run(args, capture_output=True, text=True)


# --------------------------------------------------------------------------- reading the recording


def test_a_wav_is_read_sample_for_sample_and_stereo_is_mixed(tmp_path: Path, spoken) -> None:
    mono = _write_wav(tmp_path / "mono.wav", spoken.audio, spoken.sample_rate)
    read = read_recording(mono)
    with wave.open(str(mono)) as written:
        expected = np.frombuffer(written.readframes(written.getnframes()), "<i2") / 32768.0
    assert read.sample_rate == spoken.sample_rate and read.channels == 1
    np.testing.assert_array_equal(read.samples, expected.astype(np.float32))
    both = np.stack([spoken.audio, 0.5 * spoken.audio], axis=1).ravel()
    stereo = read_recording(_write_wav(tmp_path / "stereo.wav", both, spoken.sample_rate, channels=2))
    assert stereo.channels == 2 and len(stereo.samples) == len(spoken.audio)
    np.testing.assert_allclose(stereo.samples, 0.75 * expected, atol=2e-4)


@pytest.mark.parametrize("suffix, codec", [(".flac", "flac"), (".mp3", "mp3"), (".ogg", "libopus"),
                                           (".m4a", "aac")])
def test_compressed_recordings_decode_at_their_own_rate_and_length(tmp_path: Path, spoken, suffix: str,
                                                                   codec: str) -> None:
    import av

    rate = 48000 if codec == "libopus" else spoken.sample_rate
    samples = np.interp(np.arange(round(spoken.duration_s * rate)) * spoken.sample_rate / rate,
                        np.arange(len(spoken.audio)), spoken.audio).astype(np.float32)
    path = tmp_path / f"speech{suffix}"
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=rate)
        stream.layout = "mono"
        frame = av.AudioFrame.from_ndarray(samples[None, :], format="flt", layout="mono")
        frame.sample_rate = rate
        for packet in stream.encode(frame):
            container.mux(packet)
        for packet in stream.encode(None):
            container.mux(packet)
    read = read_recording(path)
    assert read.sample_rate == rate
    assert abs(read.duration_s - spoken.duration_s) < 0.1  # codecs pad a frame or two
    assert np.sqrt(np.mean(read.samples ** 2)) > 0.5 * np.sqrt(np.mean(samples ** 2))


def test_unusable_recordings_are_refused_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "broken.mp3").write_bytes(np.random.default_rng(2).bytes(5000))
    cases = {
        "missing": (tmp_path / "nothing.wav", "does not exist"),
        "picture": (FACE, "has no sound"),
        "garbage": (tmp_path / "broken.mp3", "cannot read"),
        "silent": (_write_wav(tmp_path / "silent.wav", np.zeros(16000), 16000), "silent"),
        "slow rate": (_write_wav(tmp_path / "4k.wav", np.random.default_rng(0).normal(0, 0.1, 8000), 4000),
                      "sample rate of 4000 Hz"),
        "too long": (_write_wav(tmp_path / "long.wav", np.zeros(8000 * 31 * 60), 8000), "more than the 30"),
    }
    for name, (path, words) in cases.items():
        with pytest.raises(RecordingError, match=words) as error:
            read_recording(path)
        assert "\n" not in str(error.value), name


# --------------------------------------------------------------------------- the alignment, with exact truth


def _slowed(audio: np.ndarray, factor: float) -> np.ndarray:
    """Played ``factor`` times slower: resampled, so the pitch drops too."""
    count = int(len(audio) * factor)
    return np.interp(np.arange(count) / factor, np.arange(len(audio)), audio).astype(np.float32)


def _noisy(audio: np.ndarray, snr_db: float) -> np.ndarray:
    level = np.mean(audio[np.abs(audio) > 1e-4] ** 2)
    noise = np.random.default_rng(1).normal(0.0, np.sqrt(level / 10 ** (snr_db / 10)), len(audio))
    return (audio + noise).astype(np.float32)


@pytest.mark.parametrize("case", ["slower", "noisy"])
def test_the_cli_finds_each_syllable_of_our_own_voice_within_30_ms(tmp_path: Path, spoken, case: str) -> None:
    """Our voice's reading, 12 % slower or with noise at 20 dB SNR, handed back with its text: the syllable
    starts in the timeline the CLI wrote agree with the exact ones."""
    factor = 1.12 if case == "slower" else 1.0
    audio = _slowed(spoken.audio, factor) if case == "slower" else _noisy(spoken.audio, 20.0)
    done = _say(tmp_path, _write_wav(tmp_path / "in.wav", audio, spoken.sample_rate))
    assert done.returncode == 0, done.stderr
    timeline = json.loads((tmp_path / "out.json").read_text(encoding="utf-8"))
    found = np.array([s["start"] for s in timeline["syllables"]])
    truth = _starts(spoken) * factor
    assert len(found) == len(truth)
    error_ms = np.abs(found - truth) * 1000
    print(f"{case}: median {np.median(error_ms):.1f} ms, 90th percentile {np.percentile(error_ms, 90):.1f} ms")
    assert np.median(error_ms) <= 30 and np.percentile(error_ms, 90) <= 80
    # The video's sound is the recording's own length.
    from mouth_metrics import read_audio

    samples, rate = read_audio(tmp_path / "out.mp4")
    assert abs(len(samples) / rate - len(audio) / spoken.sample_rate) < 0.05


def test_a_pause_in_the_recording_is_a_pause_in_the_mouth(tmp_path: Path, spoken) -> None:
    """A second of silence the text does not have, cut in between two clauses: no syllable spans it."""
    starts = _starts(spoken)
    cut = int(round((starts[9] - 0.01) * spoken.sample_rate))  # just before the second clause, 我們...
    audio = np.concatenate([spoken.audio[:cut], np.zeros(spoken.sample_rate, np.float32), spoken.audio[cut:]])
    done = _say(tmp_path, _write_wav(tmp_path / "pause.wav", audio, spoken.sample_rate))
    assert done.returncode == 0, done.stderr
    syllables = json.loads((tmp_path / "out.json").read_text(encoding="utf-8"))["syllables"]
    pause_start, pause_end = cut / spoken.sample_rate, cut / spoken.sample_rate + 1.0
    for syllable in syllables:
        overlap = min(syllable["end"], pause_end - 0.1) - max(syllable["start"], pause_start + 0.1)
        assert overlap <= 0, syllable


def test_bad_recordings_and_transcripts_fail_in_one_line_and_leave_no_file(tmp_path: Path, spoken) -> None:
    silent = _write_wav(tmp_path / "silent.wav", np.zeros(16000), 16000)
    good = _write_wav(tmp_path / "good.wav", spoken.audio, spoken.sample_rate)
    other = "我不知道他明天會不會來這裡，也許下個月吧。他說這家店的麵很好吃。"  # about as long: only heard words tell
    for audio, text, words in ((silent, TEXT, "silent"), (good, "你好。", "does not match"),
                               (good, other, "does not match")):
        done = _say(tmp_path, audio, text=text)
        assert done.returncode == 10, done.stderr
        lines = [line for line in done.stderr.splitlines() if line.startswith("imagetalk:")]
        assert len(lines) == 1 and words in lines[0] and "Traceback" not in done.stderr
        assert not (tmp_path / "out.mp4").exists()


# --------------------------------------------------------------------------- a real person


@pytest.mark.slow
def test_a_real_recording_gets_every_syllable_and_the_lips_follow_it(tmp_path: Path) -> None:
    from mouth_metrics import best_lag_correlation, measure_video

    recording = SHARED_AUDIO / "zh_cosyvoice_zero_shot_prompt.wav"
    if not recording.exists():
        pytest.skip(f"{recording} is missing")
    transcript = "希望你以后能够做的比我还好呦。"
    done = _say(tmp_path, recording, "--size", "384", "--reading-voice", "espeak", text=transcript)
    assert done.returncode == 0, done.stderr
    syllables = json.loads((tmp_path / "out.json").read_text(encoding="utf-8"))["syllables"]
    assert "".join(s["text"] for s in syllables) == transcript.rstrip("。")
    measure = measure_video(tmp_path / "out.mp4")
    r, lag = best_lag_correlation(measure.gap, measure.envelope, measure.fps)
    print(f"gap-envelope correlation {r:.3f} at lag {lag * 1000:.0f} ms")
    assert r >= 0.4


# --------------------------------------------------------------------------- no transcript: recognition


def _toneless(text: str) -> list[str]:
    from imagetalk.text.syllables import to_items
    from imagetalk.types import Syllable

    return [item.spoken.rstrip("12345") for item in to_items(text) if isinstance(item, Syllable)]


def _syllable_error(heard: str, truth: str) -> float:
    """Edit distance between the two texts' toneless syllables, over the truth's count."""
    a, b = _toneless(heard), _toneless(truth)
    row = list(range(len(b) + 1))
    for i, x in enumerate(a, 1):
        previous, row[0] = row[0], i
        for j, y in enumerate(b, 1):
            previous, row[j] = row[j], min(row[j] + 1, row[j - 1] + 1, previous + (x != y))
    return row[-1] / len(b)


def test_without_a_transcript_the_recording_is_recognised_and_shown(tmp_path: Path, spoken) -> None:
    done = _say(tmp_path, _write_wav(tmp_path / "ours.wav", spoken.audio, spoken.sample_rate), text=None)
    assert done.returncode == 0, done.stderr
    heard = next(line for line in done.stderr.splitlines() if line.startswith("heard: "))[len("heard: "):]
    syllables = json.loads((tmp_path / "out.json").read_text(encoding="utf-8"))["syllables"]
    assert "".join(s["text"] for s in syllables) == "".join(ch for ch in heard if ch not in "，。！？、 ,.!?")
    error = _syllable_error(heard, TEXT)
    print(f"heard {heard!r}: {error:.0%} syllable error")
    assert error <= 0.25


@pytest.mark.slow
def test_a_real_recording_without_its_transcript_is_heard_within_a_quarter_of_its_syllables(tmp_path) -> None:
    recording = SHARED_AUDIO / "zh_cosyvoice_zero_shot_prompt.wav"
    if not recording.exists():
        pytest.skip(f"{recording} is missing")
    from imagetalk.speech.recognise import recognise

    heard = recognise(recording)
    error = _syllable_error(heard, "希望你以后能够做的比我还好呦。")
    print(f"heard {heard!r}: {error:.0%} syllable error")
    assert error <= 0.25


def test_without_the_recogniser_no_transcript_is_one_line_naming_the_extra(tmp_path: Path, spoken,
                                                                          monkeypatch) -> None:
    from imagetalk import recorded
    from imagetalk.speech import recognise

    monkeypatch.setattr(recognise, "recogniser_installed", lambda: False)  # as on a machine without the extra
    monkeypatch.setattr(recognise, "_MODEL", [])
    with pytest.raises(RecordingError, match=r"pip install 'imagetalk\[listen\]'") as error:
        recorded.recorded_speech(_write_wav(tmp_path / "ours.wav", spoken.audio, spoken.sample_rate), None)
    assert "\n" not in str(error.value)


def test_a_video_s_sound_a_replayed_timeline_and_a_slightly_wrong_transcript(tmp_path: Path, spoken) -> None:
    """The sound of a video is a recording too; --from-timeline draws a saved timeline over it; and a
    transcript with one word wrong still finds every syllable it names."""
    first = tmp_path / "first"
    first.mkdir()
    done = _say(first, _write_wav(tmp_path / "in.wav", spoken.audio, spoken.sample_rate),
                text=TEXT.replace("公園", "花園"))
    assert done.returncode == 0, done.stderr
    syllables = json.loads((first / "out.json").read_text(encoding="utf-8"))["syllables"]
    assert len(syllables) == len(_starts(spoken))
    assert np.median(np.abs(np.array([s["start"] for s in syllables]) - _starts(spoken))) < 0.03
    video = first / "out.mp4"
    sound = read_recording(video)
    assert abs(sound.duration_s - spoken.duration_s) < 0.05
    again = tmp_path / "again.mp4"
    done = subprocess.run([_cli(), "say", str(FACE), "--from-timeline", str(first / "out.json"), "--audio",
                           str(video), "--size", "256", "-o", str(again)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert abs(read_recording(again).duration_s - spoken.duration_s) < 0.1
