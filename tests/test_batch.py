"""``imagetalk batch`` from outside: a real jobs file, the real CLI, a real local pool and a real Ray cluster.

The Ray tests start a one-machine cluster (``ray start --head`` on loopback, token authentication on)
and stop it at the end. Jobs are tiny (128 px, a few frames a second, two to four syllables) so the
whole file stays near a minute.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from imagetalk.batch.jobs import read_jobs

SRC = Path(__file__).resolve().parents[1] / "src"
FACE = SRC / "imagetalk" / "data" / "faces" / "demo_face.png"
TEXTS = ["你好", "再見", "謝謝你", "早安", "大家好", "我們走吧", "晚安", "好的"]
SMALL = {"size": "128", "fps": "10"}


def run_batch(*args: str, env: dict[str, str] | None = None, timeout: float = 240) -> subprocess.CompletedProcess:
    base = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "imagetalk.cli", "batch", *args], capture_output=True, text=True,
                          env={**base, **(env or {})}, timeout=timeout)


def write_csv(path: Path, rows: list[dict[str, str]], encoding: str = "utf-8") -> Path:
    columns = list(dict.fromkeys(name for row in rows for name in row))
    with path.open("w", encoding=encoding, newline="") as handle:
        writer = csv.DictWriter(handle, columns)
        writer.writeheader()
        writer.writerows(rows)
    return path


def results(out: Path) -> dict[int, dict]:
    lines = (out / "results.jsonl").read_text(encoding="utf-8").splitlines()
    rows = [json.loads(line) for line in lines]
    assert len({row["row"] for row in rows}) == len(rows), "one line per job"
    return {row["row"]: row for row in rows}


def parts_left(out: Path) -> list[Path]:
    return [path for path in out.rglob("*") if ".part" in path.name]


def ten_jobs(folder: Path) -> Path:
    """Eight good jobs (the bundled face, relative paths, a few options) and two bad rows."""
    shutil.copy(FACE, folder / "face.png")
    rows = [{"image": "face.png", "text": text, "output": f"v/{index}.mp4", "seed": str(index), **SMALL}
            for index, text in enumerate(TEXTS)]
    rows[1]["voice"] = "espeak"
    rows[2]["emotion"] = "happy:0.5"
    rows.insert(3, {"image": "no_such_face.png", "text": "你好", "output": "bad1.mp4", **SMALL})
    rows.insert(6, {"image": "face.png", "text": "", "output": "bad2.mp4", **SMALL})
    return write_csv(folder / "jobs.csv", rows)


def check_video(path: Path) -> None:
    """Frames and a sound track, of the same length."""
    import av

    with av.open(str(path)) as container:
        video, audio = container.streams.video[0], container.streams.audio[0]
        frames = sum(1 for _ in container.decode(video))
        video_s = frames / float(video.average_rate)
    with av.open(str(path)) as container:
        samples = sum(frame.samples for frame in container.decode(container.streams.audio[0]))
        audio_s = samples / audio.rate
    assert frames >= 5 and video.width <= 128 and video.height == 128
    assert abs(audio_s - video_s) < 0.1, (audio_s, video_s)


# ----------------------------------------------------------------------------- the jobs file


def test_rows_are_read_by_the_say_parser_with_its_messages(tmp_path):
    shutil.copy(FACE, tmp_path / "face.png")
    rows = [{"image": "face.png", "text": "你好", "output": "a.mp4", "no-blink": "true", "box": ""},
            {"image": "face.png", "text": "你好", "output": "b.mp4", "no-blink": "", "box": "1,2,3"},
            {"image": "face.png", "text": "你好", "output": "a.mp4", "no-blink": "", "box": ""},
            {"image": "face.png", "text": "你好", "output": "../c.mp4", "no-blink": "", "box": ""}]
    jobs = read_jobs(write_csv(tmp_path / "jobs.csv", rows, "cp950"), tmp_path / "out")
    assert jobs[0].error is None and "--image" not in jobs[0].argv and "--no-blink" in jobs[0].argv
    assert jobs[0].argv[0] == str(tmp_path / "face.png") and jobs[0].key
    say = subprocess.run([sys.executable, "-m", "imagetalk.cli", "say", str(FACE), "你好", "--box", "1,2,3"],
                         capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(SRC)})
    assert say.returncode == jobs[1].exit_code == 2
    assert say.stderr.strip() == f"imagetalk: {jobs[1].error}"  # the very line 'say' prints
    assert "also row 1's" in jobs[2].error and "not inside the --out folder" in jobs[3].error


def test_keys_follow_the_inputs_not_the_spelling(tmp_path):
    shutil.copy(FACE, tmp_path / "face.png")
    lines = [{"image": "face.png", "text": "你好", "output": "a.mp4", "size": 128},
             {"image": "face.png", "text": "你好", "output": "b.mp4", "size": "128", "fps": 30},
             {"image": "face.png", "text": "你好!", "output": "c.mp4", "size": 128}]
    path = tmp_path / "jobs.jsonl"
    path.write_text("\n".join(json.dumps(line, ensure_ascii=False) for line in lines), encoding="utf-8")
    first, same, other = read_jobs(path, tmp_path)
    assert first.key == same.key != other.key  # fps 30 is the default; the text differs


def test_an_unknown_column_fails_the_whole_file(tmp_path):
    shutil.copy(FACE, tmp_path / "face.png")
    jobs = write_csv(tmp_path / "jobs.csv", [{"image": "face.png", "text": "你好", "output": "a.mp4", "sise": "1"}])
    result = run_batch(str(jobs), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith("imagetalk: jobs file") and "'sise'" in result.stderr


# ----------------------------------------------------------------------------- the local pool


def test_local_pool_makes_checks_and_isolates(tmp_path):
    shutil.copy(FACE, tmp_path / "face.png")
    cv2.imwrite(str(tmp_path / "wall.png"), np.full((200, 200, 3), 200, np.uint8))
    rows = [{"image": "face.png", "text": "你好", "output": "a.mp4", **SMALL},
            {"image": "wall.png", "text": "你好", "output": "b.mp4", **SMALL},
            {"image": "face.png", "text": "早安", "output": "c.mp4", **SMALL}]
    jobs, out = write_csv(tmp_path / "jobs.csv", rows), tmp_path / "out"
    checked = run_batch(str(jobs), "--out", str(out), "--dry-run", "--workers", "1")
    assert checked.returncode == 1, checked.stderr
    assert "row 2: no face found" in checked.stderr and "dry run: 2 of 3 rows check out" in checked.stderr
    assert not list(out.glob("*.mp4")) and not (out / "results.jsonl").exists()
    made = run_batch(str(jobs), "--out", str(out), "--workers", "2")
    assert made.returncode == 1, made.stderr
    report = results(out)
    assert [report[row]["status"] for row in (1, 2, 3)] == ["ok", "failed", "ok"]
    assert report[2]["exit_code"] == 4 and report[2]["error"].startswith("no face found")
    assert {(out / "a.mp4").exists(), (out / "c.mp4").exists(), (out / "b.mp4").exists()} == {True, False}
    assert "batch: 2 ok, 0 skipped, 1 failed" in made.stderr and not parts_left(out)


# ----------------------------------------------------------------------------- a real Ray cluster


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def ray_cluster():
    """A one-machine Ray cluster with token authentication: ``(address, env)`` for the driver."""
    pytest.importorskip("ray")
    ray_command = Path(sys.executable).with_name("ray")
    if not ray_command.exists():
        pytest.skip("the ray command is not installed beside this Python")
    temp = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # Ray's socket paths must stay short
    port = _free_port()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]),
           "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    start = [str(ray_command), "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
             "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}"]
    subprocess.run(start, env=env, check=True, capture_output=True, timeout=120)
    try:
        yield f"127.0.0.1:{port}", env
    finally:
        subprocess.run([str(ray_command), "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_ten_jobs_two_bad_rows_then_a_second_run_skips(tmp_path, ray_cluster):
    address, env = ray_cluster
    jobs, out = ten_jobs(tmp_path), tmp_path / "out"
    first = run_batch(str(jobs), "--out", str(out), "--ray", address, env=env)
    assert first.returncode == 1, first.stderr
    report = results(out)
    assert len(report) == 10
    bad = {row for row, line in report.items() if line["status"] == "failed"}
    assert bad == {4, 7}
    assert report[4]["exit_code"] == 3 and "does not exist" in report[4]["error"]
    assert report[7]["exit_code"] == 5 and "text is empty" in report[7]["error"]
    good = [line for line in report.values() if line["status"] == "ok"]
    assert len(good) == 8 and all(line["worker"] and line["seconds"] > 0 and line["key"] for line in good)
    assert len({line["worker"] for line in good}) == 2  # both actors worked
    videos = sorted(out.glob("v/*.mp4"))
    assert len(videos) == 8 and not (out / "bad1.mp4").exists() and not (out / "bad2.mp4").exists()
    assert not parts_left(out) and not list(out.glob(".imagetalk-probe*"))
    check_video(videos[0])
    stamps = {path: path.stat().st_mtime_ns for path in videos}

    again = run_batch(str(jobs), "--out", str(out), "--ray", address, env=env)
    assert again.returncode == 1
    assert "batch: 0 ok, 8 skipped, 2 failed" in again.stderr
    assert {path: path.stat().st_mtime_ns for path in videos} == stamps
    good_only = write_csv(tmp_path / "good.csv", list(csv.DictReader(jobs.open(encoding="utf-8")))[:3])
    started = time.perf_counter()
    quick = run_batch(str(good_only), "--out", str(out), "--ray", address, env=env)
    assert quick.returncode == 0 and "0 ok, 3 skipped, 0 failed" in quick.stderr
    assert time.perf_counter() - started < 15  # no cluster is even joined: nothing is left to do


def _writer_of(part_glob: str, folder: Path) -> int | None:
    """The pid of the process that has a file matching ``part_glob`` in ``folder`` open for writing."""
    parts = {str(path) for path in folder.glob(part_glob)}
    if not parts:
        return None
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if any(os.readlink(fd) in parts for fd in (entry / "fd").iterdir()):
                return int(entry.name)
        except OSError:
            continue
    return None


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["local", "ray"])
def test_a_worker_killed_mid_job_is_retried_and_leaves_no_part(tmp_path, engine, request):
    env = {}
    where = ["--workers", "2"]
    if engine == "ray":
        address, env = request.getfixturevalue("ray_cluster")
        where = ["--ray", address]
    shutil.copy(FACE, tmp_path / "face.png")
    long_text = "今天我們一起學習中文，先說你好，再說謝謝，最後說再見。" * 2  # a second or more of writing to catch
    rows = [{"image": "face.png", "text": long_text, "output": "long.mp4", "size": "192", "fps": "20"},
            {"image": "face.png", "text": "你好", "output": "short.mp4", **SMALL}]
    jobs, out = write_csv(tmp_path / "jobs.csv", rows), tmp_path / "out"
    base = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]), **env}
    batch = subprocess.Popen([sys.executable, "-m", "imagetalk.cli", "batch", str(jobs), "--out", str(out), *where],
                             env=base, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.monotonic() + 180
    while killed is None and time.monotonic() < deadline and batch.poll() is None:
        pid = _writer_of(".long.*.part.mp4", out) if out.is_dir() else None
        if pid is not None:
            os.kill(pid, 9)  # the worker, in the middle of writing the video
            killed = pid
        time.sleep(0.02)
    _, stderr = batch.communicate(timeout=240)
    assert killed is not None, f"the long job was never seen writing: {stderr}"
    assert batch.returncode == 0, stderr
    report = results(out)
    assert report[1]["status"] == "ok" and report[1]["attempts"] == 2, report
    assert report[1]["worker"].split(":")[1] != str(killed)
    assert not parts_left(out)
    assert (out / "long.mp4").stat().st_size > 10_000 and (out / "short.mp4").exists()
