"""Speed of the live player (imagetalk play) at 512 px, with SDL's dummy video and audio drivers.

    python benchmarks/bench_live.py [--frames 300] [--trials 5] [--voices espeak,neural]

Prints two tables:

* frames per second of the render loop (events + frame_at + blit + flip, no waiting), idle, while
  speaking and with the mask overlay, with the ratio to a baseline that only blits one static frame;
* latency from Enter to the start of sound and motion for a 10-syllable sentence, speaking it in one
  go (pipeline.speak) or clause by clause (streamed, the first clause plays while the rest is made),
  measured with the loop running at 60 fps. The first syllable's sound comes the lead silence later
  (``pipeline.lead_for``: as long as the mouth needs to shape it, paper §4.1 rule 1), shown as its own
  column.
"""

from __future__ import annotations

import argparse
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

SENTENCE = "大家好，今天天氣真的很好。"  # 3 + 7 = 10 syllables
LONG = "大家好，今天天氣真的很好，我們一起去公園散步，看看花，聽聽鳥叫，然後回家吃飯。"


def streamed(text: str, voice: str, rate: float):
    """What ``pipeline.speak_stream`` would do (see docs/live.md): the speech stage's clause iterator."""
    from imagetalk.speech import speak_clauses
    from imagetalk.text.syllables import to_items

    return speak_clauses(pipeline._voice(voice), to_items(text), rate)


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--voices", default="espeak,neural")
    args = parser.parse_args()
    with resources.as_file(resources.files("imagetalk").joinpath("data", "faces", "demo_face.png")) as path:
        face_path = str(path)

    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs\n")
    settings = pipeline.Settings(voice="espeak")
    with live.LivePlayer([face_path], settings, headless=True, measure=False) as player:
        width, height = player.frame_size
        player.wait_warm()
        player.run(max_frames=30)  # warm up
        idle, idle_max = loop_fps(player, args.frames)
        player.say(LONG)
        while player.audio_position() is None:
            player.step()
        speaking_before = player.stats().speaking_frames
        speaking, speaking_max = loop_fps(player, min(args.frames, 200))
        assert player.stats().speaking_frames - speaking_before > 0.9 * min(args.frames, 200)
        player.toggle_overlay()
        overlay, overlay_max = loop_fps(player, min(args.frames, 200))
        player.toggle_overlay()
        frame = np.ascontiguousarray(player._frame_at(1.0))
    base = baseline_fps(frame, args.frames)

    print(f"render loop at {width}x{height} (long side 512 px), {args.frames} frames, no waiting")
    print(f"| {'loop':<28} | {'fps':>7} | {'ms/frame':>8} | {'slowest ms':>10} | {'vs baseline':>11} |")
    print(f"|{'-' * 30}|{'-' * 9}|{'-' * 10}|{'-' * 12}|{'-' * 13}|")
    for name, fps, slowest in (("baseline: blit a static frame", base, float("nan")), ("idle", idle, idle_max),
                               ("speaking", speaking, speaking_max), ("speaking + mask overlay", overlay,
                                                                      overlay_max)):
        print(f"| {name:<28} | {fps:7.0f} | {1000 / fps:8.2f} | {slowest:10.1f} | {fps / base:11.3f} |")

    print(f"\nEnter to first sound and motion, {SENTENCE!r} (10 syllables), loop paced at 60 fps, "
          f"median of {args.trials}")
    print(f"| {'voice':<8} | {'mode':<9} | {'median ms':>9} | {'min ms':>7} | {'max ms':>7} | {'+ lead: sound ms':>16} |")
    print(f"|{'-' * 10}|{'-' * 11}|{'-' * 11}|{'-' * 9}|{'-' * 9}|{'-' * 18}|")
    for voice in args.voices.split(","):
        for mode, stream in (("whole", None), ("streamed", streamed)):
            try:
                pipeline.speak("啊", voice)  # the voice loaded, as after the player's warm-up
                first = next(iter(streamed(SENTENCE, voice, 1.0)))
                lead_ms = 1000 * pipeline.lead_for(first, pipeline.Settings(voice=voice), live.LEAD_S)
            except Exception as error:  # noqa: BLE001 - a voice not installed is reported, not fatal
                print(f"| {voice:<8} | {mode:<9} | {'n/a':>9} | {type(error).__name__}: {error}")
                break
            with live.LivePlayer([face_path], pipeline.Settings(voice=voice), headless=True, measure=False,
                                 stream=stream, warm=False) as player:
                player.pace = True
                player.run(max_seconds=0.5)
                for _ in range(args.trials):
                    player.say(SENTENCE)
                    while player.speaking:
                        player.run(max_frames=player.stats().frames + 6)
                    player.run(max_seconds=0.3)
                latencies = player.stats().latencies_ms
            print(f"| {voice:<8} | {mode:<9} | {statistics.median(latencies):9.0f} | {min(latencies):7.0f} | "
                  f"{max(latencies):7.0f} | {statistics.median(latencies) + lead_ms:16.0f} |")
    print("\n(motion starts with the first sample; the first syllable is heard after the lead silence, in which "
          "the mouth takes its first shape)")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
