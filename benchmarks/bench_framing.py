"""Benchmark the framed render (``--frame``) against the whole image's, in one run, at 512 px.

The picture is a full-length portrait: the astronaut pasted into the top of a 970 x 2204 canvas (the
mask placed by her face box, as in ``tests/test_framing.py``). Each framing gets its own
:class:`~imagetalk.view.FaceView` at long side 512 and draws the same talking, head-moving poses
with ``view.render`` (a new frame each time, as the video writer and the live window do). Prints
ms per frame, ms per output megapixel, the share of the frame the moving face redraws (the renderer's
dirty box) and ms per redrawn megapixel; and, for each crop, the route it replaces: the whole image
drawn at the crop's scale and then cut.

Run: ``python benchmarks/bench_framing.py [--frames N]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import skimage.data

from imagetalk import pipeline
from imagetalk.render.face import warm_up
from imagetalk.view import FaceView, frame_box


def portrait() -> pipeline.Face:
    canvas = np.random.default_rng(0).integers(30, 90, (2204, 970, 3)).astype(np.uint8)
    canvas[:512, 229:741] = skimage.data.astronaut()
    return pipeline.fit_face(canvas, box_px=(410, 67, 93, 107))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150)
    args = parser.parse_args()
    warm_up()
    face = portrait()
    settings = pipeline.Settings(voice="espeak", life=pipeline.LifeSettings(head=2.0))
    speech = pipeline.pad_speech(pipeline.speak("爸爸打馬，媽媽怕。我們今天去公園散步。", "espeak"))
    timeline = pipeline.animate(speech, settings, seed=1)
    print(f"load: {os.getloadavg()[0]:.2f} (1 min); {args.frames} frames of a talking, head-moving face, 512 px")
    print(f"{'frame':6} {'crop (source px)':>22} {'output':>9} {'ms/frame':>9} {'ms/Mpx':>7} {'dirty':>6} "
          f"{'ms/dirty Mpx':>12} {'whole, then cut':>16}")
    for framing in ("full", "bust", "face"):
        view = FaceView.of(face, 512, crop_px=frame_box(face, framing))
        poses = [view.pose(timeline, (i / 30.0) % timeline.duration_s) for i in range(args.frames)]
        best, dirty = _time(view, poses)
        width, height = view.size_px
        crop = ",".join(map(str, view.crop_px))
        line = (f"{framing:6} {crop:>22} {width:>4}x{height:<4} {best:9.2f} {best / (width * height / 1e6):7.1f} "
                f"{dirty:6.0%} {best / (dirty * width * height / 1e6):12.1f}")
        if framing != "full":
            scale = width / (view.crop_px[2] - view.crop_px[0])
            whole = FaceView.of(face, round(face.image.shape[0] * scale))
            cut, _ = _time(whole, poses[: max(10, args.frames // 5)], repeat=1)
            line += f" {cut:10.2f} ms ({whole.size_px[0]}x{whole.size_px[1]})"
        print(line)


def _time(view: FaceView, poses: list[np.ndarray], repeat: int = 3) -> tuple[float, float]:
    """Best ms per frame over ``repeat`` runs, and the mean share of the frame the renderer redrew."""
    view.render(poses[0])  # the renderer is made on first draw
    best, boxes = float("inf"), []
    for _ in range(repeat):
        start = time.perf_counter()
        for vertices in poses:
            view.render(vertices)
            box = view.renderer.last_box
            boxes.append(0 if box is None else (box[2] - box[0]) * (box[3] - box[1]))
        best = min(best, (time.perf_counter() - start) / len(poses) * 1e3)
    return best, float(np.mean(boxes)) / (view.size_px[0] * view.size_px[1])

if __name__ == "__main__":
    main()
