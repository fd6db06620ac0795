"""Speed of the live player (imagetalk play) at 512 px, with SDL's dummy video and audio drivers.

    python benchmarks/bench_live.py [--frames 300] [--changes 60] [--trials 5] [--voices espeak,neural]

Prints three tables:

* frames per second of the render loop (events + pose + render + blit + flip, no waiting), idle, while
  speaking and with the mask overlay, with the ratio to a baseline that only blits one static frame;
* the cost of a change of utterance (a piece of speech starts: it is placed on the clock and the timeline
  composed again), median and 90th percentile over 60 changes, beside what the player did before;
* latency from Enter to the start of sound and motion for a 10-syllable sentence, speaking it in one
  go (pipeline.speak) or clause by clause (streamed, the first clause plays while the rest is made),
  measured with the loop running at 60 fps. The first syllable's sound comes the lead silence later
  (``pipeline.lead_for``: as long as the mouth needs to shape it, paper §4.1 rule 1), shown as its own
  column.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time
from importlib import resources

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ["SDL_AUDIODRIVER"] = "dummy"
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

import numpy as np  # noqa: E402
import pygame  # noqa: E402

from imagetalk import pipeline  # noqa: E402
from imagetalk.live import player as live  # noqa: E402
from imagetalk.live.clock import ManualClock  # noqa: E402
from imagetalk.live.schedule import KEEP_S, Schedule  # noqa: E402
from imagetalk.types import MouthKey, Timeline  # noqa: E402

SENTENCE = "大家好，今天天氣真的很好。"  # 3 + 7 = 10 syllables
LONG = "大家好，今天天氣真的很好，我們一起去公園散步，看看花，聽聽鳥叫，然後回家吃飯。"


def streamed(text: str, voice: str, rate: float):
    """Clause by clause (the player's default): the first clause plays while the rest is made."""
    return pipeline.speak_stream(text, voice, rate)


def whole(text: str, voice: str, rate: float):
    """In one go: the whole text is made before it plays."""
    return [pipeline.speak(text, voice, rate)]


def baseline_fps(frame: np.ndarray, frames: int) -> float:
    pygame.display.init()
    screen = pygame.display.set_mode((frame.shape[1], frame.shape[0] + 52))
    started = time.perf_counter()
    for _ in range(frames):
        pygame.event.get()
        screen.blit(pygame.image.frombuffer(frame, (frame.shape[1], frame.shape[0]), "RGB"), (0, 0))
        pygame.display.flip()
    return frames / (time.perf_counter() - started)


def loop_fps(player: live.LivePlayer, frames: int) -> tuple[float, float]:
    player._stats.max_frame_ms = 0.0
    before = player.stats()
    player.run(max_frames=before.frames + frames)
    after = player.stats()
    return (after.frames - before.frames) / (after.work_s - before.work_s), after.max_frame_ms


def render_loop(face_path: str, frames: int) -> list[tuple[str, float, float]]:
    """fps idle, speaking and with the overlay, and of the blit-only baseline: (name, fps, slowest ms)."""
    settings = pipeline.Settings(voice="espeak")
    with live.LivePlayer([face_path], settings, headless=True, measure=False) as player:
        player.wait_warm()
        player.run(max_frames=30)  # warm up
        idle, idle_max = loop_fps(player, frames)
        player.say(LONG)
        while player.audio_position() is None:
            player.step()
        speaking_before = player.stats().speaking_frames
        speaking, speaking_max = loop_fps(player, min(frames, 200))
        assert player.stats().speaking_frames - speaking_before > 0.9 * min(frames, 200)
        player.toggle_overlay()
        overlay, overlay_max = loop_fps(player, min(frames, 200))
        player.toggle_overlay()
        frame = np.ascontiguousarray(player.view.frame(player.schedule.timeline(player.clock.time), 1.0))
    base = baseline_fps(frame, frames)
    return [("baseline: blit a static frame", base, float("nan")), ("idle", idle, idle_max),
            ("speaking", speaking, speaking_max), ("speaking + mask overlay", overlay, overlay_max)]


def old_compose(schedule: Schedule, now: float) -> Timeline:
    """The composite as the player made it before: every piece kept shifted again and joined from scratch."""
    rest = Timeline(0.0, (MouthKey(0.0, "rest"),))
    kept = [piece for piece in schedule.playing if piece.end_s + KEEP_S > now]
    mouth = pipeline.concat([rest, *(pipeline.shift(piece.timeline, piece.start_s) for piece in kept)])
    life = dataclasses.replace(pipeline.since(schedule.idle, now - KEEP_S), emotions=tuple(schedule.emotions))
    return pipeline.with_mouth(life, mouth)


def change_cost(face_path: str, changes: int) -> dict[str, list[float]]:
    """Milliseconds each change of utterance costs a frame, on the real player, headless, on a stepped clock.

    LONG is spoken clause by clause with espeak, again and again; every clause's start is a change. The
    player's own figure (placing the piece and composing, ``LiveStats.changes_ms``) is set beside what the
    player did before, at the same moment and on the same state: composing from scratch (the previous
    commit), and a new view with its renderer plus composing from scratch (before FaceView).
    """
    clock = ManualClock()
    figures: dict[str, list[float]] = {"scratch": [], "view": []}
    with live.LivePlayer([face_path], pipeline.Settings(voice="espeak"), headless=True, measure=False,
                         clock=clock, threaded=False, stream=streamed, warm=False, audio=False) as player:
        player.step()
        while len(player.stats().changes_ms) < changes:
            if not player.speaking:
                player.say(LONG)
            seen = len(player.stats().changes_ms)
            player.step()
            now = player.clock.time
            if len(player.stats().changes_ms) > seen:
                began = time.perf_counter()
                old_compose(player.schedule, now)
                figures["scratch"].append((time.perf_counter() - began) * 1000)
                began = time.perf_counter()
                _ = pipeline.FaceView.of(player.face, player.settings.size).renderer
                old_compose(player.schedule, now)
                figures["view"].append((time.perf_counter() - began) * 1000)
            # Jump to just before the piece heard ends, where the next one is queued: three frames a change.
            piece = player.schedule.sounding(now)
            clock.advance(max(1 / 60, piece.end_s - 0.05 - now) if piece is not None else 1 / 60)
        figures["now"] = player.stats().changes_ms
    return figures


def first_sound(face_path: str, voices: list[str], trials: int) -> list[str]:
    """Table rows: Enter to first sound and motion, per voice, whole and streamed."""
    rows = []
    for voice in voices:
        for mode, stream in (("whole", whole), ("streamed", streamed)):
            try:
                pipeline.speak("啊", voice)  # the voice loaded, as after the player's warm-up
                first = next(iter(streamed(SENTENCE, voice, 1.0)))
                lead_ms = 1000 * pipeline.lead_for(first, pipeline.Settings(voice=voice), live.LEAD_S)
            except Exception as error:  # noqa: BLE001 - a voice not installed is reported, not fatal
                rows.append(f"| {voice:<8} | {mode:<9} | {'n/a':>9} | {type(error).__name__}: {error}")
                break
            with live.LivePlayer([face_path], pipeline.Settings(voice=voice), headless=True, measure=False,
                                 stream=stream, warm=False) as player:
                player.pace = True
                player.run(max_seconds=0.5)
                for _ in range(trials):
                    player.say(SENTENCE)
                    while player.speaking:
                        player.run(max_frames=player.stats().frames + 6)
                    player.run(max_seconds=0.3)
                latencies = player.stats().latencies_ms
            rows.append(f"| {voice:<8} | {mode:<9} | {statistics.median(latencies):9.0f} | {min(latencies):7.0f} | "
                        f"{max(latencies):7.0f} | {statistics.median(latencies) + lead_ms:16.0f} |")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--changes", type=int, default=60)
    parser.add_argument("--voices", default="espeak,neural")
    args = parser.parse_args()
    with resources.as_file(resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")) as path:
        face_path = str(path)

    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n")
    rows = render_loop(face_path, args.frames)
    base = rows[0][1]
    print(f"render loop (long side 512 px), {args.frames} frames, no waiting")
    print(f"| {'loop':<28} | {'fps':>7} | {'ms/frame':>8} | {'slowest ms':>10} | {'vs baseline':>11} |")
    print(f"|{'-' * 30}|{'-' * 9}|{'-' * 10}|{'-' * 12}|{'-' * 13}|")
    for name, fps, slowest in rows:
        print(f"| {name:<28} | {fps:7.0f} | {1000 / fps:8.2f} | {slowest:10.1f} | {fps / base:11.3f} |")

    figures = change_cost(face_path, args.changes)
    now = statistics.median(figures["now"])
    print(f"\nchange of utterance: a piece of speech starts ({len(figures['now'])} changes, espeak clauses of "
          "LONG, ms the frame spends on it)")
    print(f"| {'way':<46} | {'median ms':>9} | {'p90 ms':>7} | {'vs now':>7} |")
    print(f"|{'-' * 48}|{'-' * 11}|{'-' * 9}|{'-' * 9}|")
    for key, name in (("now", "now: place the piece, compose incrementally"),
                      ("scratch", "before: compose from scratch"),
                      ("view", "before FaceView: new view + renderer + compose")):
        values = figures[key]
        print(f"| {name:<46} | {statistics.median(values):9.3f} | {statistics.quantiles(values, n=10)[8]:7.3f} | "
              f"{statistics.median(values) / now:7.1f} |")

    print(f"\nEnter to first sound and motion, {SENTENCE!r} (10 syllables), loop paced at 60 fps, "
          f"median of {args.trials}")
    print(f"| {'voice':<8} | {'mode':<9} | {'median ms':>9} | {'min ms':>7} | {'max ms':>7} | {'+ lead: sound ms':>16} |")
    print(f"|{'-' * 10}|{'-' * 11}|{'-' * 11}|{'-' * 9}|{'-' * 9}|{'-' * 18}|")
    for row in first_sound(face_path, args.voices.split(","), args.trials):
        print(row)
    print("\n(motion starts with the first sample; the first syllable is heard after the lead silence, in which "
          "the mouth takes its first shape)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
