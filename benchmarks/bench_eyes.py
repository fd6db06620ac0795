"""What the moving eyes cost (issue 17: at most 0.3 ms a frame at 512 px), against the same render without them.

    python benchmarks/bench_eyes.py

For each face, one real utterance's timeline (espeak voice, natural gaze, blinks, head motion) is drawn at
512 px twice in the same run, frame by frame through ``FaceView.render`` with a reused buffer as the video
writer does: once as the video draws it (the gaze turning the eyes, the lids following it), once with the
gaze taken out of the timeline (what the renderer drew before issue 17). The difference per frame is the
eyes' cost; the ratio is what a user sees. Then the command line, ``imagetalk say`` with ``--gaze natural``
and with ``--gaze off``, wall time of the whole job, each the best of three.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from imagetalk import pipeline as P  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PHOTOS = ROOT / "tests" / "data" / "photos"
TEXT = "今天天氣很好，我們一起去公園散步吧。你看那邊的湖水多麼清澈。"


def faces() -> list[tuple[str, Path]]:
    return [(p.stem, p) for p in sorted(PHOTOS.glob("*.jpg"))[:3]]


def frames_of(view: P.FaceView, timeline, with_eyes: bool, frames: int = 240) -> list:
    """(vertices, tongue, gaze) of ``frames`` frames at 25 fps."""
    times = [(i / 25.0) % timeline.duration_s for i in range(frames)]
    return [(view.pose(timeline, t), view.tongue(timeline, t), view.gaze(timeline, t) if with_eyes else (0.0, 0.0))
            for t in times]


def pass_ms(view: P.FaceView, frames: list) -> float:
    """Mean ms per frame of one pass, drawn as the video writer draws (reused buffer, incremental)."""
    out = np.zeros((view.size_px[1], view.size_px[0], 3), np.uint8)
    start = time.perf_counter()
    for vertices, tongue, gaze in frames:
        view.renderer.render(vertices, out=out, incremental=True, tongue_forward=tongue, gaze_deg=gaze)
    return (time.perf_counter() - start) * 1000.0 / len(frames)


def per_frame_ms(view: P.FaceView, with_eyes: list, without: list, rounds: int = 7) -> tuple[float, float]:
    """Best pass of each, the two interleaved so that the machine's load falls on both alike."""
    a, b = float("inf"), float("inf")
    for _ in range(rounds):
        a = min(a, pass_ms(view, with_eyes))
        b = min(b, pass_ms(view, without))
    return a, b


def imagetalk_command() -> str:
    """The ``imagetalk`` script beside this Python, else the one on the PATH."""
    beside = Path(sys.executable).parent / "imagetalk"
    return str(beside) if beside.exists() else "imagetalk"


def say_s(*arguments: str) -> float:
    """The best wall time of three ``imagetalk say ARGUMENTS --voice espeak --size 512 -o OUT.mp4``."""
    best = float("inf")
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(3):
            start = time.perf_counter()
            subprocess.run([imagetalk_command(), "say", *arguments, "--voice", "espeak", "--size", "512", "-o",
                            str(Path(tmp) / "out.mp4")], check=True, capture_output=True)
            best = min(best, time.perf_counter() - start)
    return best


def cli_s(face: Path, *options: str) -> float:
    return say_s(str(face), TEXT, *options)


def main() -> None:
    load = os.getloadavg()[0]
    print(f"text: {TEXT}\nload: {load:.2f} (1 min)")
    print(f"{'face':34} {'eyes ms/f':>10} {'without':>8} {'cost ms':>8} {'ratio':>6}  target")
    print("-" * 80)
    speech = P.pad_speech(P.speak(TEXT, "espeak"))
    timeline = P.animate(speech, P.Settings(voice="espeak"), seed=1)
    still_eyes = dataclasses.replace(timeline, gaze=())
    for name, path in faces():
        image, _ = P.read_face(path)
        view = P.FaceView.of(P.fit_face(image, name), 512)
        view.frame(timeline, 0.5)  # compile and cache outside the timing
        with_eyes, without = per_frame_ms(view, frames_of(view, timeline, True), frames_of(view, still_eyes, False))
        cost = with_eyes - without
        verdict = "ok" if cost <= 0.3 else "NO"
        print(f"{name:34} {with_eyes:10.3f} {without:8.3f} {cost:8.3f} {with_eyes / without:6.2f}  <= 0.3 ms {verdict}")
    face = faces()[0][1]
    natural, off = cli_s(face, "--gaze", "natural"), cli_s(face, "--gaze", "off")
    print(f"\nimagetalk say {face.name} at 512 px: --gaze natural {natural:.2f} s, --gaze off {off:.2f} s, "
          f"ratio {natural / off:.2f}")


if __name__ == "__main__":
    main()
