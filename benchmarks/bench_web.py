"""Benchmark the web app's latency from pressing Speak to having the sound and the motion.

Starts ``imagetalk serve`` in this process (uvicorn on 127.0.0.1, a free port), uploads the astronaut
photo, loads both voices, then times over HTTP with httpx:

* ``GET /api/ping``, a trivial endpoint (the floor: HTTP and the framework);
* ``POST /speak`` with a 10-syllable sentence, for the neural voice and for espeak. The answer holds
  everything the page needs to start: the WAV and the vertex stream.

It prints the median and 90th percentile, the ratio to the trivial endpoint, and the sizes and bit rates
of the stream and the audio. The browser adds base64 decoding, inflating the stream and starting the
audio element: a few milliseconds (the page shows the total after each Speak).

Run: ``python benchmarks/bench_web.py [--runs 15]``
"""

from __future__ import annotations

import argparse
import socket
import statistics
import threading
import time

import cv2
import httpx
import uvicorn

from imagetalk.web.app import create_app, warm_up

SENTENCE = "我們明天一起去公園玩"  # 10 syllables


def _percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()
    from skimage import data

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    warm_up()
    ok, png = cv2.imencode(".png", cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    base = f"http://127.0.0.1:{port}"
    with httpx.Client(base_url=base, timeout=60) as client:
        sid = client.post("/api/face", files={"file": ("astronaut.png", png.tobytes())}).json()["session"]

        def ping() -> dict:
            client.get("/api/ping").raise_for_status()
            return {}

        def speak(voice: str):
            def run() -> dict:
                response = client.post(f"/api/s/{sid}/speak", json={"text": SENTENCE, "voice": voice})
                response.raise_for_status()
                return response.json()
            return run

        rows = []
        for name, call in (("GET /api/ping (trivial)", ping), ("POST /speak, neural voice", speak("neural")),
                           ("POST /speak, espeak", speak("espeak"))):
            call()  # warm
            times, voice, body = [], [], {}
            for _ in range(args.runs):
                start = time.perf_counter()
                body = call()
                times.append((time.perf_counter() - start) * 1000)
                voice.append(body.get("server_ms", {}).get("voice", 0.0))
            rows.append((name, statistics.median(times), _percentile(times, 0.9), statistics.median(voice), body))
    server.should_exit = True
    thread.join(5)

    floor = rows[0][1]
    print(f"Latency, {args.runs} runs each, sentence {SENTENCE!r} (10 syllables), astronaut 512x512, 30 fps")
    print()
    print("| request | median | p90 | of which the voice | ratio to trivial | speech | stream | stream bit rate | WAV |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, median, p90, voice, body in rows:
        if body:
            seconds = body["duration"]
            stream = f"{body['stream_bytes']} B"
            rate = f"{body['stream_bytes'] * 8 / seconds / 1000:.1f} kbit/s"
            wav = f"{len(body['audio']) * 3 // 4 // 1024} kB"
            speech = f"{seconds:.2f} s"
        else:
            stream = rate = wav = speech = "-"
        print(f"| {name} | {median:.1f} ms | {p90:.1f} ms | {voice:.0f} ms | {median / floor:.0f}x | {speech} | "
              f"{stream} | {rate} | {wav} |")


if __name__ == "__main__":
    main()
