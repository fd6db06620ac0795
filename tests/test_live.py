"""The live player, run headless: SDL's dummy video and audio drivers, scripted events, a fake clock."""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

import dataclasses  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from importlib import resources  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.animate.life import LifeSettings  # noqa: E402
from imagetalk.animate.pose import mouth_weights  # noqa: E402
from imagetalk.live import player as live  # noqa: E402
from imagetalk.live.clock import Clock, DeviceClock, ManualClock, to_samples  # noqa: E402
from imagetalk.live.schedule import KEEP_S, Piece, Schedule  # noqa: E402
from imagetalk.types import MouthKey, Speech, Syllable, Timeline  # noqa: E402

try:
    import pygame
except ImportError:  # the clock and the schedule are tested without it
    pygame = None
needs_pygame = pytest.mark.skipif(pygame is None, reason="the live window needs pygame")
LIVE = Path(live.__file__).parent

TEXT = "你好，大家好。"
STILL = pipeline.Settings(voice="espeak", life=LifeSettings(blink=False, head=0.0, jitter_px=0.0))


@pytest.fixture(scope="module")
def face_path():
    with resources.as_file(resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")) as path:
        yield str(path)


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def fake_stream(text: str, voice: str, rate: float):
    """A voice-free stand-in: one syllable 'ma' per character, 0.25 s each, a tone for sound."""
    sample_rate = 16000
    n = max(1, sum(char.strip("，。") != "" for char in text))
    items = tuple(Syllable("媽", "ma1", "ma1", "m", "a", "ㄇㄚ") for _ in range(n))
    spans = tuple((0.25 * k, 0.25 * (k + 1)) for k in range(n))
    t = np.arange(round(0.25 * n * sample_rate)) / sample_rate
    yield Speech((0.2 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sample_rate, items, spans, "fake")


def mouth_box(player):
    """The mouth's bounding box on the window, in window pixels, with a margin."""
    face = player.face
    width, height = player.frame_size
    groups = [player.view.poser.lip_pairs.ravel()]
    lips = face.mask.vertices_px[np.concatenate(groups)] * [width / face.image.shape[1], height / face.image.shape[0]]
    (x0, y0), (x1, y1) = lips.min(axis=0) - 4, lips.max(axis=0) + 4
    return int(x0), int(y0), int(x1), int(y1)


def mouth_pixels(player) -> np.ndarray:
    x0, y0, x1, y1 = mouth_box(player)
    return pygame.surfarray.array3d(player.surface)[x0:x1, y0:y1].astype(np.int16)


@needs_pygame
def test_headless_run_speaks_scripted_text_fast_enough(face_path):
    with live.LivePlayer([face_path], STILL, headless=True, stream=fake_stream, warm=False) as player:
        stats = player.run(script=[(0.2, ("type", TEXT)), (0.25, ("key", "return"))], max_seconds=2.0)
    assert stats.frames > 30
    assert stats.utterances == 1
    assert stats.speaking_frames > 0 and stats.mouth_open_frames > 0
    # Capacity, from the loop's own working time (the 512 px benchmark shows the margin; shared CI is slower).
    assert stats.render_fps >= 30, stats
    assert stats.latencies_ms and stats.latencies_ms[0] < 1000


@needs_pygame
def test_mouth_moves_while_speaking_and_rests_after(face_path):
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, stream=fake_stream,
                         warm=False) as player:
        player.step()
        rest = mouth_pixels(player)
        player.say("你好")  # two syllables: 0.1 s lead, 0.5 s of sound
        changed = []
        for _ in range(40):
            clock.now += 1 / 60
            player.step()
            changed.append(np.abs(mouth_pixels(player) - rest).max())
        assert max(changed) > 40  # the lips part
        assert not player.speaking
        assert np.abs(mouth_pixels(player) - rest).max() <= 2  # and close again
        stats = player.stats()
        assert stats.mouth_open_frames > 0
        assert stats.mouth_open_frames <= stats.speaking_frames + 6  # open only around the sound


@needs_pygame
def test_frame_follows_audio_position(face_path, monkeypatch):
    calls: list[float] = []
    real = pipeline.FaceView.pose

    def recording(view, timeline, time_s):
        calls.append(time_s)
        return real(view, timeline, time_s)

    monkeypatch.setattr(pipeline.FaceView, "pose", recording)
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, stream=fake_stream,
                         warm=False, audio=False) as player:
        player.step()
        player.say("你好")
        clock.now += 0.05
        shown = player.step()  # the sound starts at this frame
        assert calls[-1] == pytest.approx(shown) == pytest.approx(player.clock.time)
        (segment,) = player.schedule.playing
        assert segment.start_s == pytest.approx(shown)  # no output latency without a sound device
        for dt in (0.016, 0.1, 0.25, 0.017):  # uneven steps, as when frames drop
            clock.now += dt
            shown = player.step()
            assert calls[-1] == pytest.approx(shown) == pytest.approx(player.clock.time)
            # The frame is made for the sound's position on the same clock.
            assert player.audio_position() == pytest.approx(calls[-1] - segment.start_s)


@needs_pygame
def test_streamed_pieces_play_back_to_back(face_path):
    def two_pieces(text, voice, rate):
        yield from fake_stream("你好", voice, rate)
        yield from fake_stream("大家", voice, rate)

    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, stream=two_pieces,
                         warm=False, audio=False) as player:
        player.step()
        player.say("你好，大家")
        for _ in range(3):
            clock.now += 1 / 60
            player.step()
        first, second = player.schedule.playing
        assert second.start_s == pytest.approx(first.end_s)
        keys = [key.time_s for key in player.schedule.timeline(player.clock.time).keys]
        assert keys == sorted(keys)
        assert player.stats().utterances == 1


@needs_pygame
def test_idle_is_seamless_across_chunks(face_path):
    clock = FakeClock()
    with live.LivePlayer([face_path], pipeline.Settings(voice="espeak"), headless=True, clock=clock, warm=False,
                         audio=False, threaded=False) as player:
        clock.now += 89.0  # near the end of the first idle chunk
        player.step()
        now = player.clock.time
        before = player.view.pose(player.schedule.timeline(now), now + 0.5)
        clock.now += 2.0  # past the margin: the idle timeline is extended
        player.step()
        assert player.schedule.idle.duration_s > 120
        now = player.clock.time
        after = player.view.pose(player.schedule.timeline(now), now - 1.5)
        np.testing.assert_allclose(before, after, atol=1e-9)


@needs_pygame
def test_keys_switch_image_toggle_overlay_and_cycle_emotions(face_path, tmp_path):
    second = tmp_path / "second.png"
    image, _ = pipeline.read_face(face_path)
    import cv2

    darker = (image[:, ::-1] * 0.6).astype(np.uint8)  # mirrored and darker: another picture, still a face
    cv2.imwrite(str(second), cv2.cvtColor(np.ascontiguousarray(darker), cv2.COLOR_RGB2BGR))
    clock = FakeClock()
    with live.LivePlayer([face_path, str(second)], STILL, headless=True, clock=clock, threaded=False,
                         stream=fake_stream, warm=False, audio=False) as player:
        player.step()
        plain = pygame.surfarray.array3d(player.surface).copy()
        player.post_key("f1")
        clock.now += 0.02
        player.step()
        assert player.overlay
        assert np.abs(pygame.surfarray.array3d(player.surface).astype(int) - plain).max() > 100  # the mesh
        player.post_key("m")  # the prompt is empty: M toggles too, and is not typed
        player.post_text("m")
        clock.now += 0.02
        player.step()
        assert not player.overlay and player.typed == ""
        player.post_key("tab")
        clock.now += 0.02
        player.step()
        assert player.stats().image_index == 1
        flipped = pygame.surfarray.array3d(player.surface)
        assert np.abs(flipped.astype(int) - plain).mean() > 20
        player.post_key("tab")
        player.step()
        assert player.stats().image_index == 0
        seen = []
        for _ in range(len(pipeline.EMOTIONS) + 1):
            player.post_key("f2")
            clock.now += 0.5
            player.step()
            seen.append(player.stats().emotion)
        assert seen == [*pipeline.EMOTIONS, None]
        player.post_key("escape")
        player.step()
        assert not player._running


@needs_pygame
def test_typing_backspace_paste_and_enter(face_path):
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, stream=fake_stream,
                         warm=False, audio=False) as player:
        player.post_text("你好")
        player.post_text("嗎")
        player.post_key("backspace")
        player.step()
        assert player.typed == "你好"
        player.paste("，大家")
        player.step()
        assert player.typed == "你好，大家"
        assert player.window.shown(player.typed)  # drawn as text, or as pinyin without a CJK font
        player.post_key("return")
        clock.now += 0.02
        player.step()
        assert player.typed == "" and player.stats().utterances == 1


@needs_pygame
def test_bad_text_is_shown_not_fatal(face_path):
    with live.LivePlayer([face_path], STILL, headless=True, threaded=False, warm=False, audio=False) as player:
        player.say("★☺")  # the front end refuses text with nothing speakable
        player.step()
        player.step()
        assert player.stats().utterances == 0
        assert player.stats().messages


def test_samples_are_resampled_to_the_mixer():
    audio = np.sin(np.arange(22050) / 22050 * 2 * np.pi * 100).astype(np.float32)
    samples = to_samples(audio, 22050, 48000, 2)
    assert samples.dtype == np.int16 and samples.shape == (48000, 2)
    assert abs(int(samples[:, 0].max()) - 32767) < 50


def test_split_inputs(face_path):
    assert live.split_inputs([face_path]) == ([face_path], None)
    assert live.split_inputs([face_path, face_path, "你好"]) == ([face_path, face_path], "你好")


# ---------------------------------------------------------------------------- the parts, without pygame


def test_clock_and_schedule_need_no_pygame():
    code = ("import sys; import imagetalk.live.clock, imagetalk.live.schedule, imagetalk.live.speaker; "
            "assert 'pygame' not in sys.modules, 'pygame imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_clock_runs_pauses_and_counts_frames():
    clock = ManualClock(now=50.0, latency_s=0.01)
    assert clock.time == 0.0 and not clock.is_running
    clock.start()
    clock.advance(0.5)
    assert clock.next_frame() == pytest.approx((0.5, 0.5))
    clock.advance(0.25)
    assert clock.next_frame() == pytest.approx((0.75, 0.25))
    assert clock.heard_at() == pytest.approx(0.76)
    clock.pause()
    clock.advance(10.0)
    assert clock.is_paused and clock.time == pytest.approx(0.75)
    clock.start()
    clock.advance(0.25)
    assert clock.time == pytest.approx(1.0)
    clock.time = 3.0
    assert clock.time == pytest.approx(3.0)
    assert clock.stop() == pytest.approx((3.0, 2 / 3.0))


def test_wall_and_device_clocks():
    wall = Clock()
    wall.start()
    assert 0.0 <= wall.time < 1.0
    played = [0.0]
    device = DeviceClock(lambda: played[0])
    device.start()
    played[0] = 0.0107  # one 512-sample buffer at 48 kHz
    assert device.time == pytest.approx(0.0107) and device.latency_s == 0.0
    played[0] = 0.0  # the device was reset: the face is not sent back in time
    assert device.time == pytest.approx(0.0107)


def fake_piece(n_syllables: int, request: int = 1, first: bool = True) -> Piece:
    speech = next(fake_stream("媽" * n_syllables, "fake", 1.0))
    padded = pipeline.pad_speech(speech, pipeline.lead_for(speech, STILL), 0.0)
    return Piece(request, first, padded, pipeline.animate(padded, STILL), np.zeros((0, 1), np.int16), 0.0)


def test_schedule_starts_now_or_queues_behind_the_sound():
    schedule = Schedule(STILL)
    one, two, three = fake_piece(2), fake_piece(2, 2), fake_piece(2, 3)
    for piece in (one, two, three):
        schedule.add(piece)
    assert schedule.place(1.0, latency_s=0.01) == [(one, False)]  # heard from 1.01: until then it is queued
    assert one.start_s == pytest.approx(1.01)
    assert schedule.place(1.02, latency_s=0.01) == [(two, True)]  # three waits: the output queues one sound
    assert two.start_s == pytest.approx(one.end_s)
    assert schedule.sounding(1.2) is one and schedule.sounding(one.end_s + 0.01) is two
    assert schedule.place(1.2) == []
    assert schedule.place(two.start_s + 0.01) == [(three, True)]
    assert three.start_s == pytest.approx(two.end_s)
    later = three.end_s + 1.0
    assert not schedule.busy(later) and schedule.sounding(later) is None
    four = fake_piece(1, 4)
    schedule.add(four)
    assert schedule.place(later) == [(four, False)] and four.start_s == later


def old_composite(schedule: Schedule, pieces: list[Piece], now: float) -> Timeline:
    """What the player composed before: every piece kept shifted again, joined from scratch."""
    kept = [piece for piece in pieces if piece.end_s + KEEP_S > now]
    rest = Timeline(0.0, (MouthKey(0.0, "rest"),))
    mouth = pipeline.concat([rest, *(pipeline.shift(piece.timeline, piece.start_s) for piece in kept)])
    life = pipeline.since(schedule.idle, now - KEEP_S)
    return pipeline.with_mouth(dataclasses.replace(life, emotions=tuple(schedule.emotions)), mouth)


def test_incremental_timeline_poses_as_composing_from_scratch():
    schedule = Schedule(STILL)
    pieces, now = [], 0.5
    for n in (3, 1, 4, 2, 5, 2):
        piece = fake_piece(n)
        pieces.append(piece)
        schedule.add(piece)
        schedule.place(now)
        if n == 4:
            schedule.next_emotion(now)
        new, old = schedule.timeline(now), old_composite(schedule, pieces, now)
        assert new.emotions == old.emotions and new.blinks_s == old.blinks_s and new.head == old.head
        for t in np.arange(now - KEEP_S, piece.end_s + 1.0, 0.01):
            assert mouth_weights(new, t) == pytest.approx(mouth_weights(old, t)), t
        now = piece.end_s + (4.0 if n == 4 else 0.3)  # sometimes long enough for older pieces to drop
    assert len(schedule.playing) < len(pieces)


def test_a_change_of_utterance_shifts_only_the_new_piece(monkeypatch):
    schedule = Schedule(STILL)
    now = 0.0
    for n in range(1, 8):  # history builds up
        schedule.add(fake_piece(n))
        schedule.place(now)
        schedule.timeline(now)
        now += 0.5 * n
    shifted = []
    real = pipeline.shift
    monkeypatch.setattr(pipeline, "shift", lambda timeline, offset: shifted.append(timeline) or real(timeline, offset))
    before = schedule.compositions
    schedule.add(fake_piece(3))
    schedule.place(now)
    timeline = schedule.timeline(now)
    assert len(shifted) == 1 and not shifted[0].head  # the new piece's mouth only
    assert schedule.compositions == before + 1
    assert schedule.timeline(now + 0.1) is timeline and schedule.compositions == before + 1  # nothing changed


def test_schedule_emotions_fade_and_cycle():
    schedule = Schedule(STILL, emotion=("happy", 0.5))
    assert schedule.emotion == "happy"
    seen = [schedule.next_emotion(float(t)) for t in range(len(pipeline.EMOTIONS) + 1)]
    assert seen[-1] == "happy" and None in seen
    timeline = schedule.timeline(len(seen) + 0.0)
    assert timeline.emotions[-1].name == "happy" and timeline.emotions[-1].strength == 0.5
    held = [seg for seg in timeline.emotions if seg.end_s > len(seen)]
    assert len(held) == 1  # the others have faded out (0.3 s after each change)


@needs_pygame
def test_key_table_and_change_cost_are_recorded(face_path):
    clock = FakeClock()
    with live.LivePlayer([face_path], STILL, headless=True, clock=clock, threaded=False, stream=fake_stream,
                         warm=False, audio=False) as player:
        action = player.window.action_for
        assert action(pygame.K_v, pygame.KMOD_CTRL) == "paste" and action(pygame.K_v) is None
        assert action(pygame.K_INSERT, pygame.KMOD_SHIFT) == "paste"
        assert action(pygame.K_m) == action(pygame.K_m, pygame.KMOD_SHIFT) == "m"
        assert action(pygame.K_m, pygame.KMOD_CTRL) is None
        assert action(pygame.K_ESCAPE, pygame.KMOD_CTRL) == "quit"
        player.step()
        player.say("你好")
        clock.now += 0.02
        player.step()
        (change_ms,) = player.stats().changes_ms
        assert 0 < change_ms < 50  # about 0.2 ms; generous for shared machines


@needs_pygame
def test_f3_switches_between_the_framing_and_the_whole_image(face_path, tmp_path):
    import cv2
    import skimage.data

    canvas = np.full((1400, 600, 3), 70, np.uint8)  # a half-length portrait: the face is small in it
    canvas[:512, 44:556] = skimage.data.astronaut()
    path = tmp_path / "tall.png"
    cv2.imwrite(str(path), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR))
    clock = FakeClock()
    with live.LivePlayer([str(path), face_path], STILL, headless=True, clock=clock, threaded=False,
                         stream=fake_stream, warm=False, audio=False) as player:
        player.step()
        assert player.framing == "bust" and player.view.crop_px == pipeline.frame_box(player.face, "bust")
        assert player.view.size_px[1] == 512 and player.window.size == player.view.size_px
        player.post_key("f3")
        clock.now += 0.02
        player.step()
        assert player.framing == "full" and player.view.crop_px == (0, 0, 600, 1400)
        assert player.window.size == player.view.size_px == (220, 512)
        player.post_key("tab")  # the demo face is a head shot, shown whole: F3 still means "the other one"
        player.step()
        assert player.framing == "bust"
