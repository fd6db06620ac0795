"""Long jobs: render 1, 10 and 30 minutes of speech to MP4; memory must stay flat and sound and picture in sync.

Run: ``python benchmarks/bench_long.py [--minutes 1 10 30] [--neural-minutes 1 10] [--size 512] [--keep DIR]``.

Each job is a separate ``imagetalk say`` process (the astronaut photo, 512 px): the espeak voice for
every length in ``--minutes``, the neural voice for those in ``--neural-minutes`` (``--neural-minutes``
with no value skips it). While a job runs, the resident memory of its whole process tree (the encoder
runs inside it, but any child would count) is read from ``/proc`` ten times a second; the peak is
reported, and its ratio to the 1-minute job of the same voice in the same run (the baseline). At the
end the MP4 is decoded with PyAV: the video's length is its frame count over the frame rate, the
audio's its decoded samples less the AAC priming frame, and their difference is given in frames (it
must be under one). Prints one table row per job.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import threading
import time
from pathlib import Path

# A sentence repeated with a changing number, so the text is not one phrase over and over.
_SENTENCE = "今天天氣很好，我們一起去公園散步。第{n}次說話的時候，大家都很開心。"
_SAMPLE_HZ = 10.0


def _chars_per_second(voice: str) -> float:
    """How many characters of the text ``voice`` speaks per second (measured on five sentences)."""
    from imagetalk import pipeline

    sample = "".join(_SENTENCE.format(n=n) for n in range(1, 6))
    speech = pipeline.speak(sample, voice)
    return len(sample) / speech.duration_s


def make_text(minutes: float, chars_per_s: float) -> str:
    """Text that a voice speaking ``chars_per_s`` characters a second says in about ``minutes`` minutes."""
    wanted = minutes * 60 * chars_per_s
    parts, total, n = [], 0, 1
    while total < wanted:
        part = _SENTENCE.format(n=n)
        parts.append(part)
        total += len(part)
        n += 1
    return "".join(parts)


def _tree(pid: int) -> list[int]:
    """``pid`` and all its descendants, from ``/proc/PID/task/*/children``."""
    found, todo = [], [pid]
    while todo:
        current = todo.pop()
        found.append(current)
        try:
            for task in os.listdir(f"/proc/{current}/task"):
                with open(f"/proc/{current}/task/{task}/children") as handle:
                    todo.extend(int(child) for child in handle.read().split())
        except OSError:  # the process ended meanwhile
            continue
    return found


def tree_rss_mb(pid: int) -> float:
    """Resident memory of a process and its descendants, in MB (``VmRSS``; 0 once they are gone)."""
    total_kb = 0
    for member in _tree(pid):
        try:
            with open(f"/proc/{member}/status") as handle:
                for line in handle:
                    if line.startswith("VmRSS:"):
                        total_kb += int(line.split()[1])
                        break
        except OSError:
            continue
    return total_kb / 1024


class PeakSampler:
    """Samples a process tree's resident memory on a thread at about ``hz`` times a second; keeps the peak."""

    def __init__(self, pid: int, hz: float = _SAMPLE_HZ) -> None:
        self.peak_mb = 0.0
        self._pid, self._period = pid, 1.0 / hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.peak_mb = max(self.peak_mb, tree_rss_mb(self._pid))
            self._stop.wait(self._period)

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.peak_mb


def stream_durations(path: Path) -> tuple[float, float, int]:
    """(video seconds, audio seconds, fps) of an MP4, read from its packets.

    Video: the number of frames over the frame rate. Audio: where its last
    packet ends (its pts plus duration: the encoder marks how much of the last
    AAC frame is real), counted from 0 (the priming packet before 0 is not
    played). Decoding instead would round the audio up to whole 1024-sample
    frames, and subtracting the priming frame from that rounds it down.
    """
    import av

    with av.open(str(path)) as container:
        video, audio = container.streams.video[0], container.streams.audio[0]
        fps = int(round(float(video.average_rate)))
        frames, audio_end = 0, 0
        for packet in container.demux(video, audio):
            if packet.size == 0:
                continue
            if packet.stream.type == "video":
                frames += 1
            else:
                audio_end = max(audio_end, packet.pts + packet.duration)
        audio_s = float(audio_end * audio.time_base)
    return frames / fps, audio_s, fps


def run_job(image: Path, voice: str, minutes: float, size: int, folder: Path, chars_per_s: float) -> dict[str, object]:
    """One ``imagetalk say`` process; its wall time, peak memory and the written file's stream lengths."""
    text_file = folder / f"text_{voice}_{minutes:g}min.txt"
    text_file.write_text(make_text(minutes, chars_per_s), encoding="utf-8")
    out = folder / f"long_{voice}_{minutes:g}min.mp4"
    command = ["imagetalk", "say", str(image), "--text-file", str(text_file), "-o", str(out), "--voice", voice,
               "--size", str(size), "--quiet"]
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sampler = PeakSampler(process.pid)
    _stdout, stderr = process.communicate()
    peak = sampler.stop()
    elapsed = time.perf_counter() - started
    row: dict[str, object] = {"voice": voice, "minutes": minutes, "size": size, "exit": process.returncode,
                              "seconds": round(elapsed, 1), "peak_rss_mb": round(peak, 1)}
    if process.returncode != 0:
        row["error"] = [line for line in stderr.splitlines() if line.startswith("imagetalk:")][-1:]
        return row
    video_s, audio_s, fps = stream_durations(out)
    row.update(speech_min=round(audio_s / 60, 2), video_s=round(video_s, 3), audio_s=round(audio_s, 3), fps=fps,
               sync_frames=round(abs(video_s - audio_s) * fps, 2), realtime_factor=round(video_s / elapsed, 2),
               mp4_mb=round(out.stat().st_size / 2**20, 1))
    return row


def _print_row(row: dict[str, object], baseline: float | None) -> None:
    ratio = f"{row['peak_rss_mb'] / baseline:.2f}" if baseline else "-"
    print(f"{row['voice']:>7} {row.get('speech_min', '-')!s:>7} {row['seconds']:>7} {row['peak_rss_mb']:>8} "
          f"{ratio:>5} {row.get('video_s', '-')!s:>9} {row.get('audio_s', '-')!s:>9} "
          f"{row.get('sync_frames', '-')!s:>6} {row.get('realtime_factor', '-')!s:>6}"
          + (f"  exit {row['exit']} {row['error']}" if "error" in row else ""), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="*", default=[1, 10, 30], help="espeak job lengths")
    parser.add_argument("--neural-minutes", type=float, nargs="*", default=[1, 10], help="neural job lengths")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--keep", type=Path, help="keep the texts and videos in this folder")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args()
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")  # as the CLI does: LiteRT's banner is noise here
    import cv2
    from skimage import data

    with tempfile.TemporaryDirectory() as scratch:
        folder = args.keep or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        image = folder / "astronaut.png"
        cv2.imwrite(str(image), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
        rows = []
        print(f"{'voice':>7} {'speech':>7} {'wall s':>7} {'peak MB':>8} {'ratio':>5} {'video s':>9} "
              f"{'audio s':>9} {'frames':>6} {'x real':>6}")
        print(f"{'':>7} {'min':>7} {'':>7} {'':>8} {'to 1m':>5} {'':>9} {'':>9} {'off':>6}")
        for voice, lengths in (("espeak", args.minutes), ("neural", args.neural_minutes)):
            if not lengths:
                continue
            chars_per_s = _chars_per_second(voice)
            baseline = None
            for minutes in lengths:
                row = run_job(image, voice, minutes, args.size, folder, chars_per_s)
                rows.append(row)
                if minutes == 1 and row["exit"] == 0:
                    baseline = float(row["peak_rss_mb"])
                _print_row(row, baseline)
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
