"""The code now against an earlier revision, interleaved in one run: start-up, drawing and the CLI's say.

Machines here are shared and noisy, so absolute figures drift from run to run; a ratio of two versions
measured in turns, in the same minutes, does not. The earlier revision is checked out into a temporary
git worktree and run from its own ``src/`` (``PYTHONPATH``), with the same interpreter and packages.

    python benchmarks/bench_before_after.py                 # against 2d10c7f, before the FaceView split
    python benchmarks/bench_before_after.py --rev HEAD~5 --runs 5

Rows:

* ``imagetalk --help`` and ``imagetalk pinyin 你好``: wall time and peak RSS of a fresh process.
* drawing a talking frame at 512 px: the per-frame cost through each version's own API (the old
  ``pipeline.renderer(face, timeline)(t)``; now ``FaceView.frame(timeline, t)``), on the same poses.
* ``imagetalk say`` with espeak at 512 px: the path users run, end to end.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEFORE = "2d10c7f"
TEXT = "你好，我是圖像說話。給我一張臉，我就能說中文。今天天氣很好，我們一起去公園散步吧。"

# Frame drawing through either version's API: the old one had pipeline.renderer, the new one FaceView.
DRAW = r"""
import sys, time, numpy as np
from skimage import data
from imagetalk import pipeline as P
face = P.fit_face(data.astronaut(), "astronaut")
speech = P.pad_speech(P.speak("爸爸打馬，媽媽怕。我們今天去公園散步。", "espeak"))
timeline = P.animate(speech, P.Settings(voice="espeak", size=512), seed=1)
if hasattr(P, "renderer"):
    draw = P.renderer(face, timeline, P.Settings(size=512))
else:
    view = P.FaceView.of(face, 512)
    draw = lambda t: view.frame(timeline, t)
times = [(i / 30.0) % timeline.duration_s for i in range(240)]
for t in times[:30]:
    draw(t)
began = time.perf_counter()
for t in times:
    draw(t)
print((time.perf_counter() - began) / len(times) * 1000)
"""


def _run(args: list[str], src: Path) -> tuple[float, float | None, str]:
    """Wall seconds, peak RSS in MB (by /usr/bin/time, where it exists) and standard output of one fresh
    process that imports Image Talk from ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src), "TF_CPP_MIN_LOG_LEVEL": "3"}
    timer = Path("/usr/bin/time")
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as report:
        command = [str(timer), "-f", "%M", "-o", report.name, *args] if timer.exists() else args
        began = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - began
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(args[:4])} failed: {done.stderr.strip().splitlines()[-1:]}")
        peak = int(report.read().strip().splitlines()[-1]) / 1024 if timer.exists() else None
    return wall, peak, done.stdout


def _cases(workdir: Path) -> dict[str, list[str]]:
    cli = [sys.executable, "-m", "imagetalk.cli"]
    face = workdir / "face.png"
    if not face.exists():
        import cv2
        from skimage import data

        cv2.imwrite(str(face), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    return {
        "imagetalk --help (s)": [*cli, "--help"],
        "imagetalk pinyin 你好 (s)": [*cli, "pinyin", "你好"],
        "draw a frame, 512 px (ms)": [sys.executable, "-c", DRAW],
        "imagetalk say, espeak, 512 px (s)": [*cli, "say", str(face), TEXT, "--voice", "espeak", "--size", "512",
                                              "-o", str(workdir / "out.mp4"), "--quiet"],
    }


def _peak(runs: list[tuple[float, float | None]]) -> str:
    peaks = [peak for _, peak in runs if peak is not None]
    return f"{statistics.median(peaks):.0f} MB" if peaks else "n/a"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rev", default=BEFORE, help=f"the earlier revision (default {BEFORE})")
    parser.add_argument("--runs", type=int, default=3, help="runs of each case and version, interleaved")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="imagetalk-before-") as folder:
        old = Path(folder) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), args.rev], check=True)
        try:
            results: dict[tuple[str, str], list[tuple[float, float]]] = {}
            for _ in range(args.runs):
                for name, command in _cases(Path(folder)).items():
                    for version, src in (("before", old / "src"), ("now", ROOT / "src")):
                        wall, peak, out = _run(command, src)
                        value = float(out.strip().splitlines()[-1]) if "draw" in name else wall
                        results.setdefault((name, version), []).append((value, peak))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], check=False)
    load = os.getloadavg()[0]
    print(f"\nbefore = {args.rev}, now = the working tree; median of {args.runs}, interleaved; load {load:.1f}\n")
    print("| case | before | now | now / before | peak RSS before | peak RSS now |")
    print("|---|---|---|---|---|---|")
    for name in _cases(Path(tempfile.gettempdir())):
        before = results[(name, "before")]
        now = results[(name, "now")]
        b, n = statistics.median(v for v, _ in before), statistics.median(v for v, _ in now)
        print(f"| {name} | {b:.3f} | {n:.3f} | {n / b:.2f} | {_peak(before)} | {_peak(now)} |")


if __name__ == "__main__":
    main()
