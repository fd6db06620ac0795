"""A profile of the path users run (issue 21): ``imagetalk say`` on a 60 s text at 512 px, 30 fps.

Run: ``python benchmarks/bench_long_say.py [--seconds 60] [--voices neural,espeak] [--faces A.png ...] [--size 512]
[--fps 30]``.

Four parts, in one run:

1. **The command line, from outside**, once per face and voice (the default voice, then espeak), on two
   faces: the astronaut photo, whose face is a sixth of the frame, and the packaged demo face, whose head
   fills it (so the head's motion redraws most of each frame). One ``imagetalk say`` process: its wall
   time against the audio's length (the issue's targets: 0.1 with the default voice, 0.06 with espeak),
   the CPU time of its process tree (so ``cores busy`` = CPU / wall shows how well the two cores are
   used), the tree's peak resident memory (read from ``/proc`` ten times a second; target 500 MB), and
   how long each core stood idle meanwhile (``/proc/stat``: on a loaded machine this counts other work too).
2. **The stages, inside one process**, the same job taken apart, on each face: start-up (importing the
   package, in a fresh process), text, voice, fit, animate, then per frame the pose and the drawing (warp,
   mouth interior and eyes, ``FaceView.render``), and ``frame_at`` (both; each frame is let go, as the
   command's encoder lets it go) against ``bench_render.py``'s figure for the same face and size (its
   renderer drawing incrementally into one buffer; target within 1.5x).
3. **The encoder**, on 300 of the drawn frames: the settings the MP4 uses, against the floor (libx264
   ``ultrafast``, the same library ``ffmpeg -preset ultrafast`` runs) and others, each with its CPU time per
   frame, its size, and its quality as luma PSNR against the drawn frames and against the MP4's own
   settings.
4. **The voice's two models**, alone: the acoustic model's and the vocoder's real-time factors (CPU seconds
   per second of speech) with one and with two threads.

Prints a table of each; the ratios are to the audio's length (or to the baseline named), measured in the
same run.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

import numpy as np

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


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def from_outside(face: Path, text: str, voice: str, args: argparse.Namespace, out: Path) -> dict[str, object]:
    """Wall and CPU seconds, peak MB and each core's idle seconds of one ``imagetalk say``."""
    idle_before, cpu_before, start = cpu_idle_s(), _children_cpu_s(), time.perf_counter()
    process = subprocess.Popen([imagetalk_command(), "say", str(face), text, "--voice", voice, "--size",
                                str(args.size), "--fps", str(args.fps), "-o", str(out), "--quiet"],
                               stderr=subprocess.PIPE, text=True)
    sampler = PeakSampler(process.pid)
    _, errors = process.communicate()
    wall, peak = time.perf_counter() - start, sampler.stop()
    if process.returncode != 0:
        raise SystemExit(f"imagetalk say failed: {errors.strip().splitlines()[-1]}")
    return {"wall": wall, "cpu": _children_cpu_s() - cpu_before, "peak": peak,
            "idle": [after - before for before, after in zip(idle_before, cpu_idle_s(), strict=True)]}


def startup_s() -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import imagetalk.pipeline"], check=True)
    return time.perf_counter() - start


def speech_stages(text: str, args: argparse.Namespace) -> tuple[dict[str, float], object]:
    """Seconds of the text and voice stages in this process, and the speech."""
    from imagetalk import pipeline
    from imagetalk.text.syllables import to_items

    timed: dict[str, float] = {}
    start = time.perf_counter()
    to_items(text)
    timed["text"] = time.perf_counter() - start
    start = time.perf_counter()
    speech = pipeline.speak_padded(text, args.voices[0])
    timed["voice"] = time.perf_counter() - start
    return timed, speech


def drawing_stages(face_path: Path, speech, args: argparse.Namespace) -> tuple[dict[str, float], list]:
    """Seconds of each drawing stage of the job on one face in this process, and 300 drawn frames."""
    from bench_render import make_renderer, talking_vertices, timeit

    from imagetalk import pipeline

    timed: dict[str, float] = {}

    def clock(name: str, work):
        start = time.perf_counter()
        result = work()
        timed[name] = time.perf_counter() - start
        return result

    settings = pipeline.Settings(voice=args.voices[0], size=args.size, fps=args.fps)
    face = clock("fit", lambda: pipeline.fit_face(pipeline.read_face(face_path)[0], face_path.name))
    timeline = clock("animate", lambda: pipeline.animate(speech, settings, 0))
    video = pipeline.video_of(face, speech, timeline, settings)
    view = video.view
    view.frame(video.timeline, 0.0)  # kernels compiled or loaded outside the timing
    times = [index / video.fps for index in range(video.n_frames)]
    poses = clock("pose", lambda: [view.pose(video.timeline, t) for t in times])
    kept: list[np.ndarray] = []
    boxes: list[float] = []  # the share of each frame that was drawn (the rest is the still picture)
    width, height = view.size_px

    def draw() -> None:
        for index, (vertices, t) in enumerate(zip(poses, times, strict=True)):
            frame = view.render(vertices, view.tongue(video.timeline, t), view.gaze(video.timeline, t),
                                view.depth(video.timeline, t))
            box = view.renderer.last_box
            boxes.append(0.0 if box is None else (box[2] - box[0]) * (box[3] - box[1]) / (width * height))
            if index < 300:
                kept.append(frame.copy())

    parts = _time_the_parts(view.renderer)
    clock("draw", draw)
    timed.update({f"  draw: {name}": seconds for name, seconds in parts.items()})
    timed["drawn share of each frame (mean)"] = float(np.mean(boxes))

    def frames_as_the_cli_takes_them() -> None:
        for t in times:  # each frame goes to the encoder and is let go: none is kept here
            video.frame_at(t)

    clock("frame_at (pose and draw)", frames_as_the_cli_takes_them)
    # bench_render's figure: the same face at the same size, drawn incrementally into one buffer.
    renderer = make_renderer(face, view.size_px if face.image.shape[1::-1] != tuple(view.size_px) else None)
    buffer = np.empty((view.size_px[1], view.size_px[0], 3), np.uint8)
    vertices = talking_vertices(face)
    renderer.render(vertices[0], out=buffer)
    timed["bench_render figure"] = timeit(lambda v: renderer.render(v, out=buffer, incremental=True), vertices) \
        * len(times)
    return timed, kept


def _time_the_parts(renderer) -> dict[str, float]:
    """Wrap the renderer's warp, mouth interior and eyes so that their seconds add up in the dict returned."""
    spent = {"warp": 0.0, "mouth interior": 0.0, "eyes": 0.0}
    owners = [(renderer._warper, "warp", "warp"), (renderer._mouth, "paint", "mouth interior")]
    owners += [(eye, "paint", "eyes") for eye in renderer._eyes]
    for owner, method, name in owners:
        work = getattr(owner, method)

        def timed(*args, _work=work, _name=name, **kwargs):
            start = time.perf_counter()
            try:
                return _work(*args, **kwargs)
            finally:
                spent[_name] += time.perf_counter() - start

        setattr(owner, method, timed)
    return spent


_ENCODINGS = (("the MP4's settings", None), ("floor: ultrafast crf 18", {"preset": "ultrafast", "crf": "18"}),
              ("superfast crf 18", {"preset": "superfast", "crf": "18"}),
              ("veryfast crf 18, 1 thread", {"preset": "veryfast", "crf": "18", "threads": "1"}))


def _encode(frames: list[np.ndarray], options: dict[str, str], fps: int, path: Path) -> tuple[float, float]:
    """Wall and CPU seconds (all threads) of encoding ``frames`` to ``path`` with libx264 ``options``."""
    import av

    from imagetalk.media.video import _video_frame

    container = av.open(str(path), "w")
    stream = container.add_stream("libx264", rate=fps)
    stream.height, stream.width = frames[0].shape[:2]
    stream.pix_fmt, stream.options = "yuv420p", dict(options)
    stream.codec_context.time_base = Fraction(1, fps)
    usage, start = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    for index, rgb in enumerate(frames):
        frame = _video_frame(rgb, "yuv420p")  # converted as the MP4 writer does
        frame.pts, frame.time_base = index, Fraction(1, fps)
        container.mux(stream.encode(frame))
    container.mux(stream.encode(None))
    container.close()
    after = resource.getrusage(resource.RUSAGE_SELF)
    return time.perf_counter() - start, after.ru_utime + after.ru_stime - usage.ru_utime - usage.ru_stime


def _luma(frames) -> np.ndarray:
    return np.stack([f @ np.array([0.299, 0.587, 0.114], np.float32) for f in frames])


def _decoded(path: Path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24").astype(np.float32) for f in container.decode(video=0)]


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    error = float(np.mean((a - b) ** 2))
    return float("inf") if error == 0 else 10 * np.log10(255.0**2 / error)


def encoders(frames: list[np.ndarray], fps: int, folder: Path) -> list[tuple[str, float, float, int, float, float]]:
    """Per setting: CPU ms and wall ms a frame, KB, luma PSNR against the drawn frames and the MP4's settings."""
    from imagetalk.media.formats import FORMATS

    ours = dict(FORMATS[".mp4"].options)
    source = _luma([f.astype(np.float32) for f in frames])
    rows, reference = [], None
    for name, options in _ENCODINGS:
        path = folder / f"encoding{len(rows)}.mp4"
        wall, cpu = _encode(frames, options or ours, fps, path)
        luma = _luma(_decoded(path))
        reference = luma if reference is None else reference
        rows.append((name, cpu * 1000 / len(frames), wall * 1000 / len(frames), path.stat().st_size // 1024,
                     _psnr(luma, source), _psnr(luma, reference)))
    return rows


def voice_models(text: str) -> list[tuple[int, float, float, float]]:
    """Per thread count: the acoustic model's and the vocoder's CPU seconds per second of speech, and the audio."""
    from imagetalk.speech import neural, neural_model
    from imagetalk.text.syllables import to_items

    rows = []
    for threads in (1, 2):
        engine = neural_model._Engine(neural.ensure_neural_weights(quiet=True), threads=threads)
        spent = {"mel": 0.0, "vocode": 0.0}
        for name in spent:
            work = getattr(engine, name)

            def timed(*a, _work=work, _name=name, **k):
                start = time.process_time()
                result = _work(*a, **k)
                spent[_name] += time.process_time() - start
                return result

            setattr(engine, name, timed)
        previous, neural_model._Engine._instance = neural_model._Engine._instance, engine
        try:
            speech = neural.NeuralVoice().speak(to_items(text))
        finally:
            neural_model._Engine._instance = previous
        rows.append((threads, spent["mel"] / speech.duration_s, spent["vocode"] / speech.duration_s,
                     speech.duration_s))
    return rows


_TARGETS = {"neural": 0.1, "espeak": 0.06}


def _faces(folder: Path) -> list[Path]:
    """The astronaut photo (skimage; the face a sixth of the frame) and the packaged demo face (the head fills it)."""
    import cv2
    from skimage import data

    import imagetalk

    astronaut = folder / "astronaut.png"
    cv2.imwrite(str(astronaut), cv2.cvtColor(data.astronaut(), cv2.COLOR_RGB2BGR))
    return [astronaut, Path(imagetalk.__file__).parent / "data" / "faces" / "demo_face.png"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="length of the speech (default 60)")
    parser.add_argument("--voices", default="neural,espeak", help="the voices, the CLI's default first")
    parser.add_argument("--faces", nargs="*", type=Path,
                        help="pictures (default: the astronaut photo and the packaged demo face)")
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--fps", type=int, default=30)
    args = parser.parse_args()
    args.voices = args.voices.split(",")

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        faces = args.faces or _faces(folder)
        print(f"load {os.getloadavg()[0]:.2f} (1 min), {os.cpu_count()} cores, {args.size} px, {args.fps} fps")
        outside = {}
        for face in faces:
            for voice in args.voices:
                text = make_text(args.seconds / 60.0, _chars_per_second(voice))
                out = folder / f"cli_{face.stem}_{voice}.mp4"
                outside[face.stem, voice] = (from_outside(face, text, voice, args, out), _audio_s(out))
        text = make_text(args.seconds / 60.0, _chars_per_second(args.voices[0]))
        spoken, speech = speech_stages(text, args)
        drawn = {face.stem: drawing_stages(face, speech, args) for face in faces}
        coded = {stem: encoders(kept, args.fps, folder) for stem, (_timed, kept) in drawn.items()}
        models = voice_models(text) if "neural" in args.voices else []
    _report(outside, spoken, speech.duration_s, drawn, coded, models, args)


def _report(outside, spoken, audio_s, drawn, coded, models, args) -> None:
    print(f"\n{'imagetalk say, from outside':40} {'seconds':>8} {'x audio':>8}  target")
    print("-" * 68)
    for (stem, voice), (run, voice_audio_s) in outside.items():
        target = _TARGETS.get(voice)
        ratio = run["wall"] / voice_audio_s
        verdict = "" if target is None else f"<= {target} {'ok' if ratio <= target else 'NO'}"
        name = f"{stem}, {voice}"
        print(f"{f'{name}: wall ({voice_audio_s:.1f} s of speech)':40} {run['wall']:8.1f} {ratio:8.3f}  {verdict}")
        print(f"{f'{name}: CPU, cores busy':40} {run['cpu']:8.1f} {run['cpu'] / voice_audio_s:8.3f}  "
              f"{run['cpu'] / run['wall']:.2f} of {os.cpu_count()}")
        print(f"{f'{name}: peak memory (MB)':40} {run['peak']:8.0f} {'':8}  <= 500 "
              f"{'ok' if run['peak'] <= 500 else 'NO'}")
        idle = ", ".join(f"{seconds / run['wall']:.0%}" for seconds in run["idle"])
        print(f"{f'{name}: each core idle':40} {'':8} {'':8}  {idle} of the wall time")
    frames = round(audio_s * args.fps)
    print(f"\n{'stages (' + args.voices[0] + ', this process)':40} {'seconds':>8} {'x audio':>8} {'ms/frame':>9}")
    print("-" * 68)
    print(f"{'start-up (import, fresh process)':40} {startup_s():8.2f}")
    for name, seconds in spoken.items():
        print(f"{name:40} {seconds:8.2f} {seconds / audio_s:8.3f}")
    for stem, (timed, _kept) in drawn.items():
        for name, seconds in timed.items():
            label = f"{stem}: {name}"
            if name.startswith("drawn share"):
                print(f"{label:40} {seconds:8.0%}")
                continue
            per_frame = (f"{seconds * 1000 / frames:9.2f}" if name in ("pose", "draw") or "frame" in name
                         or name.startswith("  draw") else "")
            print(f"{label:40} {seconds:8.2f} {seconds / audio_s:8.3f} {per_frame}")
        ratio = timed["frame_at (pose and draw)"] / timed["bench_render figure"]
        print(f"{stem + ': frame_at / bench_render':40} {ratio:8.2f} {'':8}  <= 1.5 {'ok' if ratio <= 1.5 else 'NO'}")
    for stem, rows in coded.items():
        print(f"\n{'encoder, ' + stem + ' (300 drawn frames)':34} {'CPU ms/f':>8} {'wall ms/f':>9} {'KB':>6} "
              f"{'PSNR src':>8} {'PSNR mp4':>8}")
        print("-" * 78)
        for name, cpu, wall, size, psnr_source, psnr_ours in rows:
            print(f"{name:34} {cpu:8.2f} {wall:9.2f} {size:6d} {psnr_source:8.2f} {psnr_ours:8.2f}")
    if models:
        print(f"\n{'neural voice alone (CPU s per s)':34} {'acoustic':>8} {'vocoder':>8} {'both':>8}")
        print("-" * 62)
        for threads, acoustic, vocoder, _duration in models:
            print(f"{f'{threads} thread' + ('s' if threads > 1 else ''):34} {acoustic:8.3f} {vocoder:8.3f} "
                  f"{acoustic + vocoder:8.3f}")


def _audio_s(path: Path) -> float:
    import av

    with av.open(str(path)) as container:
        audio = container.streams.audio[0]
        return float(max(p.pts + p.duration for p in container.demux(audio) if p.size) * audio.time_base)


if __name__ == "__main__":
    main()
