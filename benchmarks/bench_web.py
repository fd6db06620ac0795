"""Benchmark the web app's latency from pressing Speak to the first sound and motion (a 10-syllable sentence).

Starts ``imagetalk serve`` in its own process, as a user runs it (127.0.0.1, a free port), waits until it
has loaded both voices, and uploads the astronaut photo. Then:

* **Server**, over HTTP with httpx: ``GET /api/ping`` (the floor: HTTP and the framework); ``POST /speak``
  with ``"whole": true`` (the whole sentence made first and sent as one part: the path before streaming);
  and ``POST /speak`` streamed; each timed to its first line (the first part's WAV and frames) and to its
  last. For the neural voice and espeak.
* **Browser**, headless Chromium through Playwright (skipped without them): the page as a user has it,
  Speak clicked. Four paths, interleaved (``MODES``): a new sentence pasted and Speak clicked at once
  (``page.fill`` then ``page.click``: the page asks the server for the first part as the text arrives, and
  Speak picks it up, made or still being made); the text typed and Speak pressed after a pause (the first
  part was made when the typing paused); nothing made in advance (the page's ``prepare`` switch off: the
  voice starts when Speak is pressed); and the whole sentence made first (the page's ``whole`` switch: one
  part holding the whole sentence, through the same player; the path before streaming). Times from the
  click, measured in the page: the first part's arrival (and, on the server's clock, when it was made);
  its sound scheduled; the first audio sample reaching the output (the Web Audio clock, output latency
  included); the first syllable's sound reaching the output (that sample plus the lead silence: the
  **first sound**); the first frame drawn from the utterance's stream; the first frame drawn with the lips
  moved more than 0.5 px from where they were at the click (the **first motion**). Blink, head motion,
  jitter and the mesh overlay are off, so that only speech moves the mouth (the page still draws the idle
  face, at 15 fps without a GPU); then, in separate runs, the mouth region of the canvas itself is read
  back every frame to check the last figure.

Each figure is the median (and 90th percentile) of the runs; the four paths run in the same session,
interleaved, so that a change of load touches them alike.

Run: ``python benchmarks/bench_web.py [--runs 15] [--browser-runs 10] [--no-browser]``
"""

from __future__ import annotations

import argparse
import base64
import json
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import httpx

SENTENCE = "我們明天一起去公園玩"  # 10 syllables
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update", "--disable-sync",
        "--no-first-run", "--autoplay-policy=no-user-gesture-required", "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader"]

# Injected into the page for a cross-check: each frame (after the page has drawn it), the mouth region of the
# WebGL canvas against the same region in the first frame after the click.
WATCH = """() => {
    const w = window.watch = { started: -1, ref: null, changed: null };
    const copy = document.createElement("canvas"), ctx = copy.getContext("2d", { willReadFrequently: true });
    function region() {
        const s = window.imagetalk, g = s.info.groups, v = s.neutral;
        const ids = g.outer_lip_upper.concat(g.outer_lip_lower);
        const xs = ids.map((i) => v[2 * i] * s.scale), ys = ids.map((i) => v[2 * i + 1] * s.scale);
        const x = Math.floor(Math.min(...xs)) - 2, y = Math.floor(Math.min(...ys)) - 2;
        copy.width = Math.ceil(Math.max(...xs)) + 2 - x; copy.height = Math.ceil(Math.max(...ys)) + 6 - y;
        ctx.drawImage(document.getElementById("gl"), -x, -y);
        return ctx.getImageData(0, 0, copy.width, copy.height).data;
    }
    function tick(now) {
        requestAnimationFrame(tick);
        const u = window.imagetalk.utt;
        if (!u) return;
        if (u.started !== w.started) { w.started = u.started; w.ref = region(); w.changed = null; return; }
        if (w.changed !== null) return;
        const px = region();
        let moved = 0;
        for (let i = 0; i < px.length; i++) if (Math.abs(px[i] - w.ref[i]) > 12) moved++;
        if (moved >= 12) w.changed = Math.round(now - u.started);
    }
    requestAnimationFrame(tick);
}"""


def _percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(fraction * (len(ordered) - 1)))]


def _server(client: httpx.Client, sid: str, runs: int) -> None:
    def ping() -> tuple[float, float, float]:
        start = time.perf_counter()
        client.get("/api/ping").raise_for_status()
        elapsed = (time.perf_counter() - start) * 1000
        return elapsed, elapsed, 0.0

    bodies: dict[str, dict] = {}

    def speak(voice: str, whole: bool):
        def run() -> tuple[float, float, float]:
            start = time.perf_counter()
            first = None
            messages = []
            with client.stream("POST", f"/api/s/{sid}/speak", json={"text": SENTENCE, "voice": voice,
                                                                    "whole": whole}) as r:
                r.raise_for_status()
                for line in r.iter_lines():
                    if line.strip():
                        messages.append(json.loads(line))
                        first = first or (time.perf_counter() - start) * 1000
            end = (time.perf_counter() - start) * 1000
            if whole:  # the sizes of the whole sentence, for the bit rate
                bodies[voice] = {"duration": messages[-1]["duration"],
                                 "stream_bytes": sum(len(base64.b64decode(m["stream"])) for m in messages),
                                 "audio_bytes": sum(len(base64.b64decode(m.get("audio", ""))) for m in messages)}
            return first, end, messages[0]["voice_ms"]
        return run

    calls = [("GET /api/ping (trivial)", ping)]
    for voice in ("neural", "espeak"):
        calls += [(f"POST /speak whole: true (whole sentence), {voice}", speak(voice, whole=True)),
                  (f"POST /speak (streamed), {voice}", speak(voice, whole=False))]
    results: dict[str, list[tuple[float, float, float]]] = {name: [] for name, _ in calls}
    for _name, call in calls:
        call()  # warm
    for _ in range(runs):  # interleaved, so that a change of load touches every request alike
        for name, call in calls:
            results[name].append(call())
    floor = statistics.median(r[0] for r in results[calls[0][0]])
    print(f"Server, {runs} runs each, sentence {SENTENCE!r} (10 syllables), astronaut 512x512, 30 fps")
    print()
    print("| request | first part: median | p90 | of which the voice | whole answer: median | ratio to trivial |")
    print("|---|---|---|---|---|---|")
    for name, values in results.items():
        first = [v[0] for v in values]
        print(f"| {name} | {statistics.median(first):.1f} ms | {_percentile(first, 0.9):.1f} ms | "
              f"{statistics.median(v[2] for v in values):.0f} ms | {statistics.median(v[1] for v in values):.1f} ms | "
              f"{statistics.median(first) / floor:.0f}x |")
    for voice in ("neural", "espeak"):
        old = statistics.median(v[0] for v in results[f"POST /speak whole: true (whole sentence), {voice}"])
        new = statistics.median(v[0] for v in results[f"POST /speak (streamed), {voice}"])
        body = bodies[voice]
        kbit = body["stream_bytes"] * 8 / body["duration"] / 1000
        print(f"\n{voice}: the first part is ready after {new:.0f} ms, the whole sentence after {old:.0f} ms "
              f"(whole / streamed = {old / new:.2f}); {body['duration']:.2f} s of speech, vertex stream "
              f"{body['stream_bytes']} B ({kbit:.1f} kbit/s), WAV {body['audio_bytes'] // 1024} kB")
    print()


#: "pasted" speaks a new sentence each time (one the server has not prepared), all starting as SENTENCE does.
PASTED = ("我們今天一起去學校看", "我們後天一起去海邊走", "我們昨天一起在家裡睡")
MODES = {
    "pasted": "pasted, Speak at once",
    "typed": "typed, Speak after a pause",
    "cold": "nothing made in advance",
    "whole": "whole sentence first",
}


def _speak(page, mode: str, run: int = 0, watch: bool = False) -> dict:
    """Speak as ``mode`` says (see MODES) and return the page's marks."""
    # The comparison switches, behind the page's debug flag (web/static/debug.js).
    page.evaluate(f"() => {{ window.imagetalkDebug = Object.assign(window.imagetalkDebug || {{}}, "
                  f"{{ whole: {str(mode == 'whole').lower()}, prepare: {str(mode in ('pasted', 'typed')).lower()} }}); }}")
    text = PASTED[run % len(PASTED)] if mode == "pasted" else SENTENCE
    if page.input_value("#text") != text or mode == "pasted":
        page.fill("#text", text)  # an input event, as a paste makes: the page asks for the first part at once
    if mode == "typed":  # typed a while ago: the page has had the first part made (as it does when typing pauses)
        page.dispatch_event("#text", "input")
        page.wait_for_function("() => { const s = window.imagetalk; return s.prepared !== null && "
                               "s.prepared === s.preparedKey; }", timeout=30000)
        time.sleep(0.2)
    page.click("#speak")
    page.wait_for_function("() => { const u = window.imagetalk.utt; return u.done && u.playing && !u.active && "
                           f"u.marks.mouth !== undefined{' && window.watch.changed !== null' if watch else ''}; }}",
                           timeout=30000)
    marks = page.evaluate("() => ({ ...window.imagetalk.utt.marks, canvas: window.watch ? window.watch.changed : null })")
    time.sleep(0.3)
    return marks


def _browser(url: str, png: bytes, runs: int) -> None:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        print("Browser: skipped (pip install playwright)")
        return
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        print("Browser: skipped (no Chromium)")
        return
    keys = ("server", "firstPart", "scheduled", "audio", "sound", "motion", "mouth")
    results: dict[str, dict[str, list[float]]] = {mode: {key: [] for key in keys} for mode in MODES}
    check: list[tuple[float, float]] = []
    with tempfile.TemporaryDirectory() as folder, sync_playwright() as playwright:
        face = Path(folder) / "astronaut.png"
        face.write_bytes(png)
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        page.goto(url + "/")
        page.wait_for_function("() => window.imagetalk.ready === true", timeout=60000)
        page.set_input_files("#file", str(face))
        page.wait_for_function("() => window.imagetalk.idle !== null && window.imagetalk.frames > 3", timeout=60000)
        page.select_option("#voice", "neural")
        page.uncheck("#blink")
        page.uncheck("#show-mask")  # the mesh overlay costs software rendering a lot of each frame
        for name in ("jitter", "head"):
            page.eval_on_selector(f"#{name}", "(e) => { e.value = '0'; e.dispatchEvent(new Event('change')); }")
        time.sleep(1.0)  # the new, still, idle stream
        for index in range(runs + 1):
            for mode in MODES:
                marks = _speak(page, mode, index)
                if index:  # the first round warms up
                    for key in keys:
                        results[mode][key].append(marks[key])
        # The canvas itself, in separate runs: reading it back each frame slows the page down.
        page.evaluate(WATCH)
        for _ in range(max(3, runs // 2)):
            marks = _speak(page, "cold", watch=True)
            check.append((marks["canvas"], marks["mouth"]))
        browser.close()
    names = {"server": "request to the first part made (server clock)",
             "firstPart": "click to the first part in the page",
             "scheduled": "click to the first part's sound scheduled",
             "audio": "click to the first audio sample played (output latency included)",
             "sound": "click to the first syllable's sound played (**first sound**)",
             "motion": "click to the first frame of the utterance drawn",
             "mouth": "click to the lips drawn moving (**first motion**)"}
    print(f"Browser (headless Chromium, software WebGL), neural voice, {runs} runs each, interleaved; "
          "median (90th percentile)")
    print()
    print("| from Speak | " + " | ".join(MODES.values()) + " |")
    print("|---|" + "---|" * len(MODES))
    for key in keys:
        cells = [f"{statistics.median(results[mode][key]):.0f} ({_percentile(results[mode][key], 0.9):.0f}) ms"
                 for mode in MODES]
        print(f"| {names[key]} | " + " | ".join(cells) + " |")
    first = {mode: max(statistics.median(results[mode]["sound"]), statistics.median(results[mode]["mouth"]))
             for mode in MODES}
    print("\nFirst sound and motion (the later of the two medians): " +
          "; ".join(f"{MODES[mode]} {first[mode]:.0f} ms" for mode in MODES) +
          f". Whole sentence first / nothing made in advance = {first['whole'] / first['cold']:.2f}.")
    canvas = [c for c, _ in check]
    print(f"\nCanvas check, streamed, {len(check)} runs reading the mouth region back every frame: pixels changed "
          f"after {statistics.median(canvas):.0f} ms (median; the page's own mark in the same runs: "
          f"{statistics.median(m for _, m in check):.0f} ms)")


def _start_server(port: int) -> subprocess.Popen:
    """``imagetalk serve`` in its own process, as a user runs it; returns once both voices are loaded."""
    command = shutil.which("imagetalk")
    argv = [command] if command else [sys.executable, "-c", "import sys; from imagetalk.cli import main; sys.exit(main())"]
    server = subprocess.Popen([*argv, "serve", "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if server.poll() is not None:
            raise SystemExit(f"imagetalk serve stopped with code {server.returncode}")
        try:
            info = httpx.get(f"http://127.0.0.1:{port}/api/info", timeout=2).json()
            if {"neural", "espeak"} <= set(info.get("sample_rates", {})):  # warmed up (serve loads both)
                return server
        except httpx.HTTPError:
            pass
        time.sleep(0.2)
    server.terminate()
    raise SystemExit("imagetalk serve did not load its voices within 300 s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="server runs per request")
    parser.add_argument("--browser-runs", type=int, default=10, help="browser runs per path")
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    from skimage import data

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = _start_server(port)
    try:
        ok, png = cv2.imencode(".png", cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
        base = f"http://127.0.0.1:{port}"
        with httpx.Client(base_url=base, timeout=60) as client:
            sid = client.post("/api/face", files={"file": ("astronaut.png", png.tobytes())}).json()["session"]
            _server(client, sid, args.runs)
        if not args.no_browser:
            _browser(base, png.tobytes(), args.browser_runs)
    finally:
        server.terminate()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()


if __name__ == "__main__":
    main()
