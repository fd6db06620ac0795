"""What turning the head in depth costs (issue 18: rendering within 1.2x of the paper's flat head motion).

    python benchmarks/bench_head.py

For each face, one real utterance's timeline (espeak voice, natural gaze, blinks, head motion with nods) is
posed and drawn at 512 px twice in the same run, frame by frame as the video writer does (``FaceView.frame``):
once as the video draws it, the head turned in depth with
its depth order, and once with the head's yaw and pitch replaced by the paper's motion in the image plane
(the face shifted as far as the turn moves the nose tip, the roll kept), which is what the renderer drew
before issue 18. Then the command line: ``imagetalk say --from-timeline`` on each of the two timelines,
wall time of the whole job, each the best of three.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from bench_eyes import TEXT, faces, say_s  # noqa: E402  (the same three photos and sentence as the eyes' benchmark)

from imagetalk import pipeline as P  # noqa: E402
from imagetalk.animate.export import timeline_to_json  # noqa: E402
from imagetalk.animate.head import PIVOT_BEHIND  # noqa: E402


def flat(timeline, face_width_px: float):
    """The timeline with each yaw and pitch made a shift in the picture: the paper's head motion."""
    reach = PIVOT_BEHIND * face_width_px
    head = tuple(dataclasses.replace(k, yaw=0.0, pitch=0.0, x=k.x + reach * math.sin(math.radians(k.yaw)),
                                     y=k.y + reach * math.sin(math.radians(k.pitch))) for k in timeline.head)
    return dataclasses.replace(timeline, head=head)


def pass_ms(view: P.FaceView, timeline, frames: int = 240) -> float:
    """Mean ms per frame of posing and drawing ``frames`` frames at 25 fps, as the video writer does."""
    start = time.perf_counter()
    for i in range(frames):
        view.frame(timeline, (i / 25.0) % timeline.duration_s)
    return (time.perf_counter() - start) * 1000.0 / frames


def per_frame_ms(view: P.FaceView, turned, flat_timeline, rounds: int = 7) -> tuple[float, float]:
    """Best pass of each, the two interleaved so that the machine's load falls on both alike."""
    a, b = float("inf"), float("inf")
    for _ in range(rounds):
        a = min(a, pass_ms(view, turned))
        b = min(b, pass_ms(view, flat_timeline))
    return a, b


def cli_s(face: Path, timeline: Path) -> float:
    return say_s(str(face), "--from-timeline", str(timeline))


def main() -> None:
    load = os.getloadavg()[0]
    print(f"text: {TEXT}\nload: {load:.2f} (1 min)")
    print(f"{'face':34} {'turned ms/f':>11} {'flat':>7} {'ratio':>6}  target")
    print("-" * 72)
    speech = P.pad_speech(P.speak(TEXT, "espeak"))
    timeline = P.animate(speech, P.Settings(voice="espeak"), seed=1)
    for name, path in faces():
        image, _ = P.read_face(path)
        view = P.FaceView.of(P.fit_face(image, name), 512)
        width = view.face.mask.size_norm[0] * view.face.mask.image_size_px[0]
        flat_timeline = flat(timeline, width)
        view.frame(timeline, 0.5)  # compile and cache outside the timing
        turned_ms, flat_ms = per_frame_ms(view, timeline, flat_timeline)
        ratio = turned_ms / flat_ms
        print(f"{name:34} {turned_ms:11.3f} {flat_ms:7.3f} {ratio:6.2f}  <= 1.2 {'ok' if ratio <= 1.2 else 'NO'}")
    name, face = faces()[0]
    image, _ = P.read_face(face)
    width = P.fit_face(image, name).mask.size_norm[0] * image.shape[1]
    with tempfile.TemporaryDirectory() as tmp:
        turned_file, flat_file = Path(tmp) / "turned.json", Path(tmp) / "flat.json"
        turned_file.write_text(json.dumps(timeline_to_json(timeline)), encoding="utf-8")
        flat_file.write_text(json.dumps(timeline_to_json(flat(timeline, width))), encoding="utf-8")
        turned_s, flat_s = cli_s(face, turned_file), cli_s(face, flat_file)
    print(f"\nimagetalk say --from-timeline {face.name} at 512 px: turned in depth {turned_s:.2f} s, flat "
          f"{flat_s:.2f} s, ratio {turned_s / flat_s:.2f}")


if __name__ == "__main__":
    main()
