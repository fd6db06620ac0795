"""Long jobs: render 1, 10 and 30 minutes of speech to MP4 and check that memory stays flat.

Run: ``python benchmarks/bench_long.py [--minutes 1 10 30] [--size 512] [--keep DIR]``.

Each job is a separate ``imagetalk say`` process (espeak voice, the astronaut photo) run under
``/usr/bin/time -v`` for its peak resident memory (falling back to ``getrusage(RUSAGE_CHILDREN)``
in a fresh wrapper process when GNU time is missing). At the end the MP4's audio and video streams
are measured: their durations must agree within one frame. Prints one table row per job.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# A sentence the espeak voice speaks at about 3 characters a second; repeated with a changing
# number so the text is not one phrase over and over.
_SENTENCE = "今天天氣很好，我們一起去公園散步。第{n}次說話的時候，大家都很開心。"

_WRAPPER = """
import resource, subprocess, sys
code = subprocess.call(sys.argv[1:])
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(f"Maximum resident set size (kbytes): {peak}", file=sys.stderr)
sys.exit(code)
"""


def _chars_per_second() -> float:
    """How many characters of the text the espeak voice speaks per second (measured once)."""
    from imagetalk import pipeline

    sample = "".join(_SENTENCE.format(n=n) for n in range(1, 6))
    speech = pipeline.speak(sample, "espeak")
    return len(sample) / speech.duration_s


def make_text(minutes: float, chars_per_s: float) -> str:
    """Text that espeak speaks for about ``minutes`` minutes."""
    wanted = minutes * 60 * chars_per_s
    parts, total, n = [], 0, 1
    while total < wanted:
        part = _SENTENCE.format(n=n)
        parts.append(part)
        total += len(part)
        n += 1
    return "".join(parts)


def stream_durations(path: Path) -> tuple[float, float, int]:
    """(video seconds, audio seconds, fps) of an MP4, from the decoded streams' last timestamps."""
    import av

    with av.open(str(path)) as container:
        video = container.streams.video[0]
        audio = container.streams.audio[0]
        fps = int(round(float(video.average_rate)))
        last_video = 0.0
        frames = 0
        for packet in container.demux(video):
            if packet.pts is not None and packet.duration is not None:
                last_video = max(last_video, float((packet.pts + packet.duration) * packet.time_base))
                frames += 1
        video_s = frames / fps if frames else last_video
    with av.open(str(path)) as container:
        audio = container.streams.audio[0]
        samples = 0
        for frame in container.decode(audio):
            samples += frame.samples
        # AAC priming (encoder delay) adds one 1024-sample frame at the start.
        audio_s = max(0, samples - 1024) / audio.rate
    return video_s, audio_s, fps


def run_job(image: Path, minutes: float, size: int, folder: Path, chars_per_s: float) -> dict[str, object]:
    text_file = folder / f"text_{minutes:g}min.txt"
    text_file.write_text(make_text(minutes, chars_per_s), encoding="utf-8")
    out = folder / f"long_{minutes:g}min.mp4"
    command = ["imagetalk", "say", str(image), "--text-file", str(text_file), "-o", str(out), "--voice", "espeak",
               "--size", str(size), "--quiet"]
    gnu_time = Path("/usr/bin/time").exists()
    prefix = ["/usr/bin/time", "-v"] if gnu_time else [sys.executable, "-c", _WRAPPER]
    started = time.perf_counter()
    result = subprocess.run(prefix + command, capture_output=True, text=True)
    elapsed = time.perf_counter() - started
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", result.stderr)
    row: dict[str, object] = {"minutes": minutes, "size": size, "exit": result.returncode,
                              "seconds": round(elapsed, 1), "peak_rss_mb": round(int(peak.group(1)) / 1024, 1)
                              if peak else None}
    if result.returncode != 0:
        row["error"] = [line for line in result.stderr.splitlines() if line.startswith("imagetalk:")][-1:]
        return row
    video_s, audio_s, fps = stream_durations(out)
    row.update(video_s=round(video_s, 3), audio_s=round(audio_s, 3), fps=fps,
               durations_agree=abs(video_s - audio_s) <= 1.0 / fps + 1e-6,
               realtime_factor=round(video_s / elapsed, 2), mp4_mb=round(out.stat().st_size / 2**20, 1))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[1, 10, 30])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--keep", type=Path, help="keep the texts and videos in this folder")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args()
    import cv2
    from skimage import data

    with tempfile.TemporaryDirectory() as scratch:
        folder = args.keep or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        image = folder / "astronaut.png"
        cv2.imwrite(str(image), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
        chars_per_s = _chars_per_second()
        rows = []
        print(f"{'minutes':>7} {'size':>5} {'exit':>4} {'wall s':>7} {'peak MB':>8} {'video s':>9} "
              f"{'audio s':>9} {'agree':>5} {'x real':>6}")
        for minutes in args.minutes:
            row = run_job(image, minutes, args.size, folder, chars_per_s)
            rows.append(row)
            print(f"{row['minutes']:>7g} {row['size']:>5} {row['exit']:>4} {row['seconds']:>7} "
                  f"{row['peak_rss_mb']!s:>8} {row.get('video_s', '-')!s:>9} {row.get('audio_s', '-')!s:>9} "
                  f"{row.get('durations_agree', '-')!s:>5} {row.get('realtime_factor', '-')!s:>6}"
                  + (f"  {row['error']}" if "error" in row else ""), flush=True)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
