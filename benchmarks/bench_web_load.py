"""The web app under load, on loopback: N concurrent users, then security probes.

Run: ``python benchmarks/bench_web_load.py [--users 20] [--rounds 1] [--idle 8] [--time-limit 600]``.

The app (``imagetalk.web.app.create_app``) is served by uvicorn in a thread of this process, so this
process's RSS is the server's. Each simulated user (one thread, one httpx client) uploads its own face (the
astronaut tinted by user number), speaks its own text (espeak; a different length per user; ``POST /speak``
with ``"whole": true``, so the work is that of the runs before streaming), downloads the MP4 of that
utterance and checks it: its duration must be the one its own ``speak`` reported, and the image the server
holds for the session must be its own (no cross-talk between sessions). Latency p50/p99 per
step, throughput, errors. After the run, sessions are left idle past ``--idle`` seconds and memory is
measured again. Then the security probes: path traversal in every parameter, oversized upload and JSON, a
slow-loris upload, the CSP header.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import socket
import statistics
import threading
import time
from pathlib import Path

import numpy as np

TEXTS = ["你好。", "你好，大家好。", "今天天氣很好。", "我們一起去公園散步吧。", "給我一張臉，我就能說中文。"]


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def serve(app, port: int):
    import uvicorn

    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error", timeout_keep_alive=5)
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    return server, thread


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def face_png(user: int) -> bytes:
    import cv2
    from skimage import data

    image = data.astronaut().astype(np.int16)
    image[..., user % 3] = np.clip(image[..., user % 3] + 4 * (user + 1), 0, 255)
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image.astype(np.uint8), cv2.COLOR_RGB2BGR))
    return encoded.tobytes()


def mp4_duration(data: bytes) -> float:
    import av

    with av.open(io.BytesIO(data)) as container:
        stream = container.streams.video[0]
        frames = sum(1 for _ in container.demux(stream) if _.size)
        return frames / float(stream.average_rate)


def user_run(base: str, user: int, rounds: int, results: dict, lock: threading.Lock, stop_at: float) -> None:
    import httpx

    timings: dict[str, list[float]] = {"upload": [], "speak": [], "video": []}
    errors: list[str] = []
    with httpx.Client(base_url=base, timeout=300) as client:
        for round_index in range(rounds):
            if time.monotonic() > stop_at:
                break
            try:
                started = time.perf_counter()
                response = client.post("/api/face", files={"file": (f"u{user}.png", face_png(user), "image/png")})
                timings["upload"].append(time.perf_counter() - started)
                response.raise_for_status()
                session = response.json()["session"]
                own = client.get(f"/api/s/{session}/image.png").content
                text = TEXTS[(user + round_index) % len(TEXTS)] * (1 + user % 3)
                started = time.perf_counter()
                # The whole sentence in one part, as the load was measured before streaming: the same work.
                spoken = client.post(f"/api/s/{session}/speak", json={"text": text, "voice": "espeak", "whole": True})
                timings["speak"].append(time.perf_counter() - started)
                spoken.raise_for_status()
                lines = [json.loads(line) for line in spoken.text.splitlines() if line.strip()]
                errors.extend(f"user {user}: {line['error']}" for line in lines if line["type"] == "error")
                said = {"utt": lines[-1]["utt"], "duration": lines[-1]["duration"], "fps": lines[-1]["fps"]}
                started = time.perf_counter()
                video = client.post(f"/api/s/{session}/video", json={"utt": said["utt"]})
                timings["video"].append(time.perf_counter() - started)
                video.raise_for_status()
                duration = mp4_duration(video.content)
                if abs(duration - said["duration"]) > 2.0 / said["fps"]:
                    errors.append(f"user {user}: video {duration:.2f} s, own speech {said['duration']:.2f} s")
                if client.get(f"/api/s/{session}/image.png").content != own:
                    errors.append(f"user {user}: the session's image changed under it")
                results.setdefault("digests", []).append((user, hashlib.sha1(own).hexdigest()))
            except Exception as error:  # counted, reported
                errors.append(f"user {user}: {type(error).__name__}: {error}")
    with lock:
        for step, values in timings.items():
            results.setdefault(step, []).extend(values)
        results.setdefault("errors", []).extend(errors)


def percentile(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def load(base: str, users: int, rounds: int, time_limit: float) -> dict:
    results: dict = {}
    lock = threading.Lock()
    stop_at = time.monotonic() + time_limit
    threads = [threading.Thread(target=user_run, args=(base, u, rounds, results, lock, stop_at)) for u in range(users)]
    started = time.perf_counter()
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=time_limit + 60)
    results["wall_s"] = time.perf_counter() - started
    return results


def security(base: str, port: int) -> list[tuple[str, bool, str]]:
    """(check, passed, detail) for each probe."""
    import httpx

    checks: list[tuple[str, bool, str]] = []
    with httpx.Client(base_url=base, timeout=60) as client:
        session = client.post("/api/face", files={"file": ("a.png", face_png(0), "image/png")}).json()["session"]
        page = client.get("/")
        csp = page.headers.get("content-security-policy", "")
        strict = ("script-src 'self'" in csp and "unsafe-inline" not in csp and "unsafe-eval" not in csp
                  and "object-src 'none'" in csp and "frame-ancestors 'none'" in csp)
        checks.append(("strict CSP on /", strict, csp))
        api = client.get("/api/ping")
        checks.append(("CSP and nosniff on /api", "content-security-policy" in api.headers
                       and api.headers.get("x-content-type-options") == "nosniff", str(dict(api.headers))[:120]))
        traversal = ["../../../../etc/passwd", "..%2f..%2f..%2fetc%2fpasswd", "%2e%2e/%2e%2e/etc/passwd",
                     "....//....//etc/passwd", "/etc/passwd", "..\\..\\windows\\win.ini"]
        for probe in traversal:
            for url in (f"/static/{probe}", f"/api/s/{probe}/image.png", f"/api/s/{probe}/mask",
                        f"/api/s/{session}/{probe}"):
                response = client.get(url)
                leaked = b"root:" in response.content or b"[fonts]" in response.content
                checks.append((f"traversal GET {url}", response.status_code in (400, 404, 405, 422) and not leaked,
                               str(response.status_code)))
            response = client.post(f"/api/s/{session}/video", json={"utt": probe})
            checks.append((f"traversal utt={probe!r}", response.status_code in (400, 404, 422), str(response.status_code)))
            response = client.post("/api/face", files={"file": (probe, face_png(1), "image/png")})
            checks.append((f"traversal upload filename={probe!r}", response.status_code == 200 and
                           not Path("/etc/passwd").read_bytes().startswith(b"\x89PNG"), str(response.status_code)))
        big = b"\x89PNG" + b"\0" * (21 * 1024 * 1024)
        response = client.post("/api/face", files={"file": ("big.png", big, "image/png")})
        checks.append(("21 MB upload refused", response.status_code == 413, str(response.status_code)))
        response = client.post(f"/api/s/{session}/speak", content=json.dumps({"text": "你" * 5_000_000}),
                               headers={"content-type": "application/json"})
        checks.append(("15 MB JSON text refused", response.status_code in (413, 422), str(response.status_code)))
        deep = "[" * 100_000 + "]" * 100_000
        response = client.post(f"/api/s/{session}/mask/drag", content=deep, headers={"content-type": "application/json"})
        checks.append(("deeply nested JSON refused, server alive", response.status_code in (400, 413, 422)
                       and client.get("/api/ping").status_code == 200, str(response.status_code)))
        response = client.post(f"/api/s/{session}/speak", json={"text": "你好", "voice": "../../bin/sh"})
        checks.append(("voice path refused", response.status_code == 422, str(response.status_code)))
    checks.append(slow_loris(port))
    return checks


def slow_loris(port: int, budget_s: float = 40.0) -> tuple[str, bool, str]:
    """Send an upload's headers, then one byte every 2 s: the server should cut the connection off."""
    body_header = (b"POST /api/face HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data; boundary=x\r\n"
                   b"Content-Length: 10000000\r\n\r\n--x\r\n")
    started = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=5) as sock:
        sock.sendall(body_header)
        try:
            while time.monotonic() - started < budget_s:
                time.sleep(2.0)
                sock.sendall(b"a")
                sock.settimeout(0.01)
                try:
                    if sock.recv(1024) == b"":
                        break
                except (TimeoutError, BlockingIOError):
                    pass
        except (BrokenPipeError, ConnectionResetError):
            pass
        held = time.monotonic() - started
    cut = held < budget_s - 1
    return ("slow-loris upload cut off", cut, f"connection held {held:.0f} s (budget {budget_s:.0f} s)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--users", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--idle", type=float, default=60.0, help="session idle expiry for this run, seconds")
    parser.add_argument("--time-limit", type=float, default=600.0)
    parser.add_argument("--no-security", action="store_true")
    args = parser.parse_args()
    from imagetalk.web.app import create_app

    app = create_app(max_sessions=args.users + 4, idle_s=args.idle)
    port = free_port()
    server, thread = serve(app, port)
    base = f"http://127.0.0.1:{port}"
    import httpx

    httpx.get(f"{base}/api/ping", timeout=30)
    baseline = rss_mb()
    results = load(base, args.users, args.rounds, args.time_limit)
    peak = rss_mb()
    store = app.state.imagetalk.sessions
    live = len(store)
    time.sleep(args.idle + 1)
    httpx.post(f"{base}/api/face", files={"file": ("z.png", face_png(99), "image/png")}, timeout=60)  # triggers expiry
    import gc

    gc.collect()
    after = rss_mb()
    done = len(results.get("video", []))
    digests = {d for _, d in results.get("digests", [])}
    print(f"users {args.users} x rounds {args.rounds}: {done} complete sessions in {results['wall_s']:.1f} s, "
          f"{done / results['wall_s']:.2f} sessions/s, {len(results.get('errors', []))} errors, "
          f"{len(digests)} distinct session images")
    for step in ("upload", "speak", "video"):
        values = results.get(step, [])
        print(f"  {step:<6} n={len(values):>3}  p50 {percentile(values, 0.5) * 1000:8.0f} ms  "
              f"p99 {percentile(values, 0.99) * 1000:8.0f} ms  mean {statistics.fmean(values) * 1000 if values else 0:8.0f} ms")
    print(f"  RSS: baseline {baseline:.0f} MB, after load {peak:.0f} MB ({live} sessions), "
          f"after expiry {after:.0f} MB ({len(store)} session)")
    for error in results.get("errors", [])[:10]:
        print("  ERROR", error)
    if not args.no_security:
        failed = 0
        for name, passed, detail in security(base, port):
            failed += not passed
            if not passed or "traversal" not in name:
                print(f"  {'ok  ' if passed else 'FAIL'} {name}: {detail[:100]}")
        print(f"  security: {failed} failed")
    server.should_exit = True
    thread.join(timeout=10)


if __name__ == "__main__":
    main()
