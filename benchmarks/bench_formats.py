"""Encode speed of each output format (issue #15): frames per second written, at 512 px.

Run: ``python benchmarks/bench_formats.py [--size 512] [--frames 150] [--repeat 3] [--vp9]``.

The frames are rendered once beforehand (the astronaut saying a sentence with the espeak voice) and
cycled, so the figures are the writer's alone: encoding, muxing, the sound and the rename, with the
same second thread and queue as ``imagetalk say``. The formats take turns round by round, so all
see the same machine load, and each row gives its median and its ratio to MP4 in the same run; the
load average is printed under the table. ``--vp9`` also times other VP9 speed settings, the
measurements behind the ones in ``media/formats.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from imagetalk import pipeline
from imagetalk.media import video as media_video
from imagetalk.media.formats import FORMATS, Output

_TEXT = "你好，我是孫中山。歡迎來到台灣，今天天氣很好。"
_FPS = 25
_VP9 = {"good, cpu-used 4": {"deadline": "good", "cpu-used": "4"},
        "good, cpu-used 8": {"deadline": "good", "cpu-used": "8"},
        "realtime, cpu-used 5": {"deadline": "realtime", "cpu-used": "5"},
        "realtime, cpu-used 8": {"deadline": "realtime", "cpu-used": "8"}}


def rendered_frames(size: int) -> tuple[list[np.ndarray], np.ndarray, int]:
    """Distinct frames of a talking face (the mouth moving) and its sound."""
    from skimage import data

    face = pipeline.fit_face(data.astronaut(), "astronaut")
    video = pipeline.say(face, _TEXT, pipeline.Settings(voice="espeak", size=size, fps=_FPS))
    frames = list(itertools.islice(video.frames(), 60))
    started = time.perf_counter()  # again, warm (numba compiled, the view built): what a long job sees
    frames = list(itertools.islice(video.frames(), 60))
    print(f"rendering (pose + render) for comparison: {len(frames) / (time.perf_counter() - started):.0f} frames/s")
    return frames, np.array(video.speech.audio, np.float32), video.speech.sample_rate


def time_format(output: Output, frames: list[np.ndarray], n: int, audio: np.ndarray, rate: int) -> tuple[float,
                                                                                                          float]:
    """Wall and CPU seconds to write ``n`` frames and their sound."""
    samples = np.resize(audio, round(n * rate / _FPS))
    stream = (frames[i % len(frames)] for i in range(n))
    wall, cpu = time.perf_counter(), time.process_time()
    media_video._write(output, stream, n, _FPS, samples, rate, False)
    return time.perf_counter() - wall, time.process_time() - cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--frames", type=int, default=150, help="frames written per run")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--vp9", action="store_true", help="also time other VP9 speed settings")
    args = parser.parse_args()
    frames, audio, rate = rendered_frames(args.size)
    height, width = frames[0].shape[:2]
    cases = {suffix: fmt for suffix, fmt in FORMATS.items()}
    if args.vp9:
        base = FORMATS[".webm"]
        for label, options in _VP9.items():
            cases[f".webm ({label})"] = dataclasses.replace(base, options={**base.options, **options})
    times: dict[str, list[float]] = {name: [] for name in cases}
    cpus: dict[str, list[float]] = {name: [] for name in cases}
    sizes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as folder:
        for _round in range(args.repeat + 1):  # the first round warms up, untimed
            for name, fmt in cases.items():
                path = Path(folder) / ("out" if fmt.suffix == "/" else f"out{fmt.suffix}")
                wall, cpu = time_format(Output(path, fmt), frames, args.frames, audio, rate)
                sizes[name] = (sum(p.stat().st_size for p in path.iterdir()) if path.is_dir()
                               else path.stat().st_size)
                if _round:
                    times[name].append(wall)
                    cpus[name].append(cpu)
    mp4 = args.frames / statistics.median(times[".mp4"])
    print(f"{args.frames} frames of {width}x{height} at {_FPS} fps, median of {args.repeat}, {os.cpu_count()} cores")
    print(f"| {'format':<26} | {'frames/s':>8} | {'x mp4':>6} | {'CPU s/frame':>11} | {'kB/s of video':>13} |")
    print(f"|{'-' * 28}|{'-' * 10}:|{'-' * 7}:|{'-' * 12}:|{'-' * 14}:|")
    for name in cases:
        speed = args.frames / statistics.median(times[name])
        per_s = sizes[name] / 1000 / (args.frames / _FPS)
        label = "folder/ (PNG + WAV)" if name == "/" else name
        print(f"| {label:<26} | {speed:8.0f} | {speed / mp4:6.2f} | {statistics.median(cpus[name]) / args.frames:11.4f}"
              f" | {per_s:13.0f} |")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
