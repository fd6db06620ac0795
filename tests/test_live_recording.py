"""The live window speaks the user's own recording (issue 20): ``imagetalk play --audio`` and ``/audio PATH [TEXT]``
typed in the prompt. Headless (SDL's dummy drivers), a fake clock, no background thread; the recording is our
neural voice, whose syllable starts are exact."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"

import wave  # noqa: E402
from importlib import resources  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.live.player import audio_command  # noqa: E402
from imagetalk.settings import LifeSettings  # noqa: E402
from imagetalk.types import Syllable  # noqa: E402

pygame = pytest.importorskip("pygame")
from imagetalk import live  # noqa: E402

TEXT = "今天天氣很好，我們一起去公園散步吧。"
STILL = pipeline.Settings(voice="espeak", life=LifeSettings(blink=False, head=0.0, jitter_px=0.0))


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture(scope="module")
def face_path():
    with resources.as_file(resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")) as path:
        yield str(path)


@pytest.fixture(scope="module")
def spoken():
    return pipeline.speak(TEXT, "neural")


@pytest.fixture(scope="module")
def recording(tmp_path_factory, spoken) -> Path:
    """Our neural voice's sentence as a 16-bit WAV, in a folder whose name has a space (quoted in /audio)."""
    path = tmp_path_factory.mktemp("my talks") / "talk.wav"
    with wave.open(str(path), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(spoken.sample_rate)
        out.writeframes((np.clip(spoken.audio, -1, 1) * 32767).astype("<i2").tobytes())
    return path


#: Frames stepped per second of the fake clock: enough to see every syllable, half the frames to draw.
STEP_FPS = 15


def _lip_gaps(player, clock, seconds: float) -> list[float]:
    gaps = []
    for _ in range(round(seconds * STEP_FPS)):
        clock.now += 1 / STEP_FPS
        player.step()
        gaps.append(player.view.lip_gap_px(player.view.pose(player.schedule.timeline(player.clock.time),
                                                            player.clock.time)))
    return gaps


def test_a_typed_audio_command_plays_the_recording_with_its_syllables(face_path, recording, spoken):
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, warm=False) as player:
        player.step()
        player.post_text(f'/audio "{recording}" {TEXT}')
        player.post_key("return")
        player.step()  # the command is read, the recording aligned, its piece placed on the clock
        (piece,) = player.schedule.playing
        assert piece.start_s == pytest.approx(player.clock.time + player.clock.latency_s)  # heard after the output's
        # Its sound is the recording's, whole, after the lead the first syllable needs.
        lead = len(piece.speech.audio) - len(spoken.audio)
        assert 0 <= lead <= round(pipeline.PLAYBACK_LEAD_S * spoken.sample_rate) + 1
        with wave.open(str(recording)) as written:
            pcm = np.frombuffer(written.readframes(written.getnframes()), "<i2")
        assert np.array_equal(piece.speech.audio[lead:], (pcm / 32768).astype(np.float32)), "sample for sample"
        assert piece.speech.voice == "recording:talk.wav"
        mixer_hz = pygame.mixer.get_init()[0]  # handed to the output at its own rate, as a voice's sound
        assert len(piece.samples) == round(len(piece.speech.audio) * mixer_hz / spoken.sample_rate)
        # Every syllable in the mouth's timeline, near the voice's own starts.
        truth = np.array([span[0] for item, span in zip(spoken.items, spoken.spans_s, strict=True)
                          if isinstance(item, Syllable)]) + lead / spoken.sample_rate
        starts = np.array([syllable.start_s for syllable in piece.timeline.syllables])
        assert len(starts) == len(truth) == 16
        assert np.median(np.abs(starts - truth)) < 0.1
        # The mouth moves while it plays, and rests after.
        gaps = _lip_gaps(player, clock, piece.length_s + 0.6)
        assert max(gaps) > min(gaps) + 5 and not player.speaking
        assert player.stats().utterances == 1 and player.stats().speaking_frames > 0.9 * STEP_FPS * piece.length_s - 2


def test_without_text_the_recording_is_heard_and_bad_ones_are_one_line(face_path, recording, tmp_path):
    pytest.importorskip("faster_whisper")
    silent = tmp_path / "silent.wav"
    with wave.open(str(silent), "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(16000)
        out.writeframes(bytes(32000))
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, warm=False,
                         audio=False) as player:
        for line in ("/audio", f"/audio {tmp_path / 'missing.wav'}", f"/audio {silent}", '/audio "unclosed'):
            player.say(line)
            player.step()
        player.say_recording(str(recording))  # as ``imagetalk play face.jpg --audio FILE`` with no TEXT
        player.step()
        messages = player.stats().messages
        assert len(messages) == 5 and all("\n" not in message for message in messages), messages
        assert messages[0].startswith("/audio needs a recording")
        assert "'missing.wav' does not exist" in messages[1] and "'silent.wav' is silent" in messages[2]
        assert "quote a path with spaces" in messages[3]
        assert messages[4].startswith("heard: 今天天氣") and player.window.message == messages[4]
        assert len(player.schedule.playing) == 1 and player.stats().utterances == 1


def test_audio_command_parsing():
    assert audio_command("你好") is None and audio_command("/audios x") is None
    assert audio_command("/audio a.wav") == ("a.wav", None)
    assert audio_command('/audio "my talk.m4a" 你好 大家') == ("my talk.m4a", "你好 大家")
    assert "needs a recording" in audio_command("/audio  ")
