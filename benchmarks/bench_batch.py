"""Batch throughput (issue 22): jobs per minute, local with 1 and 2 workers and on Ray with 2 workers.

Run: ``python benchmarks/bench_batch.py [--jobs 20] [--size 512] [--fps 30] [--voice neural]``.

The same jobs each time: the bundled face says one of twenty different short sentences (about 3 s of
speech each, the default voice, 512 px at 30 fps: a short real lesson line), written by
``imagetalk batch`` from outside, with ``--force`` so that every job is made. Ray runs on a one-machine
cluster this script starts on loopback (``ray start --head --num-cpus 2``) and stops. Each figure is the
wall time of the whole command (start-up, warming the workers, the jobs, the report); the "per job" line
is the mean of the workers' own seconds from ``results.jsonl``.

Each engine runs ``--rounds`` times, interleaved, and its best run is shown. Prints a table, the scaling ratio (2 workers / 1 worker) and Ray's overhead per job against the local
pool with the same workers: (Ray wall - local wall) / jobs. Note the load average printed with it: other
work on the machine slows every row.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
FACE = SRC / "imagetalk" / "data" / "faces" / "demo_face.png"
SENTENCES = ["今天我們學習分數。", "分數有分子和分母。", "請大家打開課本。", "這是一個新的單元。", "我們先複習昨天的內容。",
             "請看黑板上的例子。", "有問題可以舉手。", "下課前有一個小測驗。", "今天的天氣很好。", "新聞報導到此結束。",
             "勇者，歡迎來到村莊。", "你需要一把新的劍嗎？", "前面的森林很危險。", "謝謝你幫助我們。", "明天見，再見。",
             "我們一起來唱歌吧。", "這個問題很有意思。", "請把作業交給老師。", "圖書館在二樓。", "祝你有美好的一天。"]


def write_jobs(folder: Path, count: int, args: argparse.Namespace) -> Path:
    shutil.copy(FACE, folder / "face.png")
    path = folder / "jobs.csv"
    with path.open("w", encoding="utf-8", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["image", "text", "output", "size", "fps", "voice", "seed"])
        for index in range(count):
            writer.writerow(["face.png", SENTENCES[index % len(SENTENCES)], f"job{index:03d}.mp4", args.size,
                             args.fps, args.voice, index])
    return path


def env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}


def run(jobs: Path, out: Path, *where: str, environment: dict[str, str]) -> tuple[float, float, list[dict]]:
    """Wall seconds of one ``imagetalk batch --force``, the CPU seconds of its process tree (the local pool's
    workers are its children; Ray's actors are not, so for Ray this is the driver's alone), and its results."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "imagetalk.cli", "batch", str(jobs), "--out", str(out), "--force",
                           "--quiet", *where], env=environment, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    if done.returncode != 0:
        raise SystemExit(f"imagetalk batch failed: {done.stderr.strip()}")
    results = [json.loads(line) for line in (out / "results.jsonl").read_text(encoding="utf-8").splitlines()]
    return wall, cpu, results


def video_sizes(folder: Path) -> tuple[list[int], float]:
    """Each MP4's bytes, and the seconds of video they hold together."""
    import av

    sizes, seconds = [], 0.0
    for path in folder.glob("*.mp4"):
        sizes.append(path.stat().st_size)
        with av.open(str(path)) as container:
            seconds += container.duration / 1e6
    return sizes, seconds


class RayHead:
    """A one-machine Ray cluster on loopback, for the length of a ``with``."""

    def __init__(self, cpus: int) -> None:
        self.cpus = cpus
        self.ray = str(Path(sys.executable).with_name("ray"))
        self.temp = tempfile.mkdtemp(prefix="rb", dir="/tmp")
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            self.port = probe.getsockname()[1]
        # Ray 2.61 asks every cluster for a token (token authentication is its default): one for this run.
        self.env = {**env(), "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}

    def __enter__(self) -> tuple[str, dict[str, str]]:
        subprocess.run([self.ray, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={self.port}",
                        f"--num-cpus={self.cpus}", "--include-dashboard=false", "--disable-usage-stats",
                        f"--temp-dir={self.temp}"], env=self.env, check=True, capture_output=True)
        return f"127.0.0.1:{self.port}", self.env

    def __exit__(self, *_exc: object) -> None:
        subprocess.run([self.ray, "stop", "--force"], env=self.env, capture_output=True)
        shutil.rmtree(self.temp, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=20)
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--fps", type=int, default=30)
    parser.add_argument("--voice", default="neural")
    parser.add_argument("--rounds", type=int, default=2, help="runs of each engine; the best is shown (default 2)")
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())} on {os.cpu_count()} cores")
    best: dict[str, tuple[float, float, list[dict]]] = {}

    def keep(name: str, measured: tuple[float, float, list[dict]]) -> None:
        if name not in best or measured[0] < best[name][0]:
            best[name] = measured

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        jobs = write_jobs(folder, args.jobs, args)
        with RayHead(2) as (address, ray_env):
            for _ in range(args.rounds):  # interleaved, so that the machine's other load falls on each alike
                for workers in (1, 2):
                    keep(f"local, {workers} worker{'s' * (workers > 1)}",
                         run(jobs, folder / f"local{workers}", "--workers", str(workers), environment=env()))
                keep("Ray, 2 workers", run(jobs, folder / "ray2", "--ray", address, "--workers", "2",
                                           environment=ray_env))
        sizes, seconds = video_sizes(folder / "local1")
    print(f"load average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"\n{args.jobs} jobs: the bundled face, one short sentence each, {args.size} px, {args.fps} fps, "
          f"voice {args.voice}; mean video {seconds / len(sizes):.2f} s, mean MP4 {sum(sizes) / len(sizes) / 1e3:.0f} "
          f"kB, {sum(sizes) / seconds * 60 / 1e6:.2f} MB per minute of video")
    print(f"{'engine (best of ' + str(args.rounds) + ')':<20} {'wall s':>7} {'jobs/min':>9} {'job in worker s':>16} "
          f"{'CPU s per job':>14}")
    for name, (wall, cpu, results) in best.items():
        per_job = sum(line["seconds"] for line in results) / len(results)
        cpu_text = f"{cpu / len(results):>14.2f}" if name.startswith("local") else f"{'(not ours)':>14}"
        print(f"{name:<20} {wall:>7.1f} {len(results) / wall * 60:>9.1f} {per_job:>16.2f} {cpu_text}")
    one, two, ray = (wall for wall, _, _ in best.values())
    print(f"\nscaling, 2 local workers / 1: {one / two:.2f}x")
    print(f"Ray's overhead per job against the local pool (2 workers): {(ray - two) / args.jobs:+.2f} s "
          f"({(ray - two) / two * 100:+.0f} % of the wall time)")


if __name__ == "__main__":
    main()
