"""A profile of the path users run (issue 21): ``imagetalk say`` on a 60 s text at 512 px, 30 fps, default voice.

Run: ``python benchmarks/bench_long_say.py [--seconds 60] [--voice neural] [--size 512] [--fps 30]``.

Two parts, in one run:

1. **The command line, from outside.** One ``imagetalk say`` process on the astronaut photo. Its wall time
   against the audio's length (the issue's target: 0.1), the peak resident memory of its process tree (read
   from ``/proc`` ten times a second; target 500 MB), and how long each core stood idle meanwhile (from
   ``/proc/stat``), so it shows whether both cores were kept busy.
2. **The stages, inside one process**, the same job taken apart: start-up (importing the package, in a fresh
   process), text, voice, fit, animate, then per frame the pose, the drawing (warp, mouth interior and eyes,
   ``FaceView.render``), and the encoding and muxing of the drawn frames (``write_video`` on frames made
   ahead). The per-frame figures are the mean over the whole video.

Prints a table of each; the ratios are to the audio's length, measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from bench_eyes import imagetalk_command  # noqa: E402
from bench_long import PeakSampler, _chars_per_second, make_text  # noqa: E402


def cpu_idle_s() -> list[float]:
    """Seconds each core has stood idle since boot (``/proc/stat``, idle and iowait)."""
    ticks = os.sysconf("SC_CLK_TCK")
    idle = []
    with open("/proc/stat") as handle:
        for line in handle:
            if line.startswith("cpu") and line[3].isdigit():
                fields = [int(v) for v in line.split()[1:]]
                idle.append((fields[3] + fields[4]) / ticks)
    return idle


def from_outside(face: Path, text: str, args: argparse.Namespace, out: Path) -> tuple[float, float, list[float]]:
    """Wall seconds, peak MB and each core's idle seconds of one ``imagetalk say``."""
    idle_before, start = cpu_idle_s(), time.perf_counter()
    process = subprocess.Popen([imagetalk_command(), "say", str(face), text, "--voice", args.voice, "--size", str(args.size),
                                "--fps", str(args.fps), "-o", str(out), "--quiet"], stderr=subprocess.PIPE, text=True)
    sampler = PeakSampler(process.pid)
    _, errors = process.communicate()
    wall, peak = time.perf_counter() - start, sampler.stop()
    if process.returncode != 0:
        raise SystemExit(f"imagetalk say failed: {errors.strip().splitlines()[-1]}")
    return wall, peak, [after - before for before, after in zip(idle_before, cpu_idle_s(), strict=True)]


def startup_s() -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import imagetalk.pipeline"], check=True)
    return time.perf_counter() - start


def stages(face_path: Path, text: str, args: argparse.Namespace, folder: Path) -> tuple[dict[str, float], float]:
    """Seconds of each stage of the same job in this process, and the audio's length."""
    from imagetalk import pipeline
    from imagetalk.media.video import write_video
    from imagetalk.text.syllables import to_items

    timed: dict[str, float] = {}

    def clock(name: str, work):
        start = time.perf_counter()
        result = work()
        timed[name] = time.perf_counter() - start
        return result

    settings = pipeline.Settings(voice=args.voice, size=args.size, fps=args.fps)
    clock("text", lambda: to_items(text))
    speech = clock("voice", lambda: pipeline.speak_padded(text, args.voice))
    face = clock("fit", lambda: pipeline.fit_face(pipeline.read_face(face_path)[0], face_path.name))
    timeline = clock("animate", lambda: pipeline.animate(speech, settings, 0))
    video = pipeline.video_of(face, speech, timeline, settings)
    view = video.view
    view.frame(video.timeline, 0.0)  # kernels compiled or loaded outside the timing
    times = [index / video.fps for index in range(video.n_frames)]
    poses = clock("pose", lambda: [view.pose(video.timeline, t) for t in times])
    drawn = clock("draw", lambda: [view.render(v, view.tongue(video.timeline, t), view.gaze(video.timeline, t)).copy()
                                   for v, t in zip(poses, times, strict=True)])
    clock("encode + mux", lambda: write_video(folder / "stages.mp4", iter(drawn), len(drawn), video.fps,
                                              speech.audio, speech.sample_rate))
    return timed, speech.duration_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the speech (default 60)")
    parser.add_argument("--voice", default="neural", help="the voice (default neural, the CLI's default)")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--fps", type=int, default=30)
    args = parser.parse_args()
    import cv2
    from skimage import data

    text = make_text(args.seconds / 60.0, _chars_per_second(args.voice))
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        face = folder / "astronaut.png"
        cv2.imwrite(str(face), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
        print(f"load {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores, voice {args.voice}, "
              f"{args.size} px, {args.fps} fps")
        timed, audio_s = stages(face, text, args, folder)
        wall, peak, idle = from_outside(face, text, args, folder / "cli.mp4")
    frames = round(audio_s * args.fps)
    print(f"\n{len(text)} characters, {audio_s:.1f} s of speech, {frames} frames\n")
    print(f"{'imagetalk say (one process)':34} {'seconds':>8} {'x audio':>8}  target")
    print("-" * 62)
    print(f"{'wall':34} {wall:8.1f} {wall / audio_s:8.3f}  <= 0.1 {'ok' if wall / audio_s <= 0.1 else 'NO'}")
    print(f"{'peak memory (MB)':34} {peak:8.0f} {'':8}  <= 500 {'ok' if peak <= 500 else 'NO'}")
    for core, seconds in enumerate(idle):
        print(f"{f'core {core} idle':34} {seconds:8.1f} {seconds / wall:8.0%}  of the wall time")
    print(f"\n{'stages (this process)':34} {'seconds':>8} {'x audio':>8} {'ms/frame':>9}")
    print("-" * 62)
    print(f"{'start-up (import, fresh process)':34} {startup_s():8.2f}")
    for name, seconds in timed.items():
        per_frame = f"{seconds * 1000 / frames:9.2f}" if name in ("pose", "draw", "encode + mux") else ""
        print(f"{name:34} {seconds:8.2f} {seconds / audio_s:8.3f} {per_frame}")
    print(f"{'sum of stages':34} {sum(timed.values()):8.2f} {sum(timed.values()) / audio_s:8.3f}")


if __name__ == "__main__":
    main()
