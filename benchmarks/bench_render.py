"""Benchmark FaceRenderer (warp + mouth + eyelids) on one CPU core, and the whole ``say`` job.

Prints ms/frame, fps and the ratio to our renderer for

* ``FaceRenderer.render`` of a talking, blinking sequence (reused buffer, incremental),
* the floor: one ``cv2.remap`` over the frame with precomputed fixed-point maps,
* the tutorial approach: per-triangle ``cv2.warpAffine`` of the bounding box plus a mask copy,

at 512x512 (the astronaut) and 1920x1080 (the astronaut placed on a 1920x1080 canvas).
``--sheet`` writes docs/render_sheet.png; ``--say`` times ``pipeline.say`` + save of a
60-second text at 512 px with the espeak voice and where the time goes.

Run: ``python benchmarks/bench_render.py [--sheet] [--say]``
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

from imagetalk import pipeline as P
from imagetalk.animate.pose import blend_offsets
from imagetalk.face.mask import expression_to_image, load_expressions, load_talk_mask
from imagetalk.render.face import FaceRenderer, warm_up

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT.parent / "shared" / "data" / "faces"


def make_renderer(face: P.Face, out_size=None) -> FaceRenderer:
    g = load_talk_mask().groups
    return FaceRenderer(face.image, face.mask.vertices_px, face.mask.triangles,
                        inner_lip_upper=g["inner_lip_upper"], inner_lip_lower=g["inner_lip_lower"],
                        outer_lip_upper=g["outer_lip_upper"], outer_lip_lower=g["outer_lip_lower"],
                        eyes=[(g["right_eye_upper"], g["right_eye_lower"]), (g["left_eye_upper"], g["left_eye_lower"])],
                        output_size=out_size)


def talking_vertices(face: P.Face, n: int = 150) -> list[np.ndarray]:
    """Posed vertices of a real utterance's first frames, with blinks and head motion."""
    speech = P.pad_speech(P.speak("爸爸打馬，媽媽怕。我們今天去公園散步。", "espeak"))
    timeline = P.animate(speech, P.Settings(voice="espeak"), seed=1)
    poser = P.Poser.for_face(face)
    pool = load_expressions()
    out = []
    for i in range(n):
        t = (i / 30.0) % timeline.duration_s
        v = P.pose_at(poser, timeline, t)
        if i % 25 < 4:  # make sure the sequence has blinks
            blink = blend_offsets(pool, {"blink": [0.5, 1.0, 0.7, 0.3][i % 25]})
            v = v + expression_to_image(face.mask, blink) - face.mask.vertices_px
        out.append(v)
    return out


def naive(img, src, tgt, tris, out):
    np.copyto(out, img)
    for t in tris:
        s, d = src[t].astype(np.float32), tgt[t].astype(np.float32)
        x, y, w, h = cv2.boundingRect(d)
        if w <= 0 or h <= 0:
            continue
        m = cv2.getAffineTransform(s, (d - (x, y)).astype(np.float32))
        patch = cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
        mask = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(mask, np.round(d - (x, y)).astype(np.int32), 1)
        x0, y0 = max(x, 0), max(y, 0)
        x1, y1 = min(x + w, out.shape[1]), min(y + h, out.shape[0])
        if x1 <= x0 or y1 <= y0:
            continue
        sub = (slice(y0 - y, y1 - y), slice(x0 - x, x1 - x))
        np.copyto(out[y0:y1, x0:x1], patch[sub], where=mask[sub].astype(bool)[:, :, None])


def timeit(fn, items, repeat=3) -> float:
    best = 1e9
    for _ in range(repeat):
        t = time.perf_counter()
        for it in items:
            fn(it)
        best = min(best, (time.perf_counter() - t) / len(items))
    return best


def bench(face: P.Face, label: str) -> list[tuple]:
    r = make_renderer(face)
    verts = talking_vertices(face)
    h, w = face.image.shape[:2]
    buf = np.empty((h, w, 3), np.uint8)
    r.render(verts[0], out=buf)
    ours = timeit(lambda v: r.render(v, out=buf, incremental=True), verts)
    boxes = []
    for v in verts:
        r.render(v, out=buf, incremental=True)
        if r.last_box:
            x0, y0, x1, y1 = r.last_box
            boxes.append((x1 - x0) * (y1 - y0) / (w * h))
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    m1, m2 = cv2.convertMaps(gx + 0.3, gy + 0.2, cv2.CV_16SC2)
    dst = np.empty_like(face.image)
    floor = timeit(lambda _: cv2.remap(face.image, m1, m2, cv2.INTER_LINEAR, dst=dst,
                                       borderMode=cv2.BORDER_REPLICATE), verts[:40])
    src = face.mask.vertices_px
    tris = face.mask.triangles
    nv = timeit(lambda v: naive(face.image, src, v, tris, dst), verts[:20], repeat=1)
    note = f"{len(src)} v / {len(tris)} tri, box {100 * np.mean(boxes):.0f}% of frame"
    return [(label, "FaceRenderer.render (warp+mouth+eyes)", ours, note),
            (label, "cv2.remap full frame, precomputed maps", floor, "the floor"),
            (label, "per-triangle warpAffine + mask (tutorial)", nv, "")]


def sheet(path: Path) -> None:
    """docs/render_sheet.png: closed/half/open mouth and mid/full blink on three faces."""
    pool = load_expressions()
    g = load_talk_mask().groups
    poses = [("neutral", {}), ("half open", {"open": 0.5}), ("open", {"open": 1.0}), ("mid", {"mid": 1.0}),
             ("mid-blink", {"blink": 0.5}), ("blink", {"blink": 1.0})]
    rows = []
    for name in ["astronaut", "cm1.png", "man_face_darek_adamkiewi_01.png"]:
        if name == "astronaut":
            from skimage import data
            img = data.astronaut()
        else:
            img = P.read_face(FACES / name)[0]
        face = P.fit_face(img, name)
        r = make_renderer(face)
        v = face.mask.vertices_px
        oval = v[list(g["face_oval"])]
        x0, y0 = np.maximum(np.floor(oval.min(0)).astype(int), 0)
        x1, y1 = np.ceil(oval.max(0)).astype(int)
        cells = []
        for label, wts in poses:
            frame = r.render(expression_to_image(face.mask, blend_offsets(pool, wts)))
            c = frame[y0:y1, x0:x1]
            c = cv2.resize(c, (260, int(260 * c.shape[0] / c.shape[1])), interpolation=cv2.INTER_AREA)
            c = cv2.copyMakeBorder(c, 22, 2, 1, 1, cv2.BORDER_CONSTANT, value=(255, 255, 255))
            cv2.putText(c, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
            cells.append(c)
        hh = max(c.shape[0] for c in cells)
        rows.append(np.hstack([cv2.copyMakeBorder(c, 0, hh - c.shape[0], 0, 0, cv2.BORDER_CONSTANT,
                                                  value=(255, 255, 255)) for c in cells]))
    ww = max(r_.shape[1] for r_ in rows)
    rows = [cv2.copyMakeBorder(r_, 0, 0, 0, ww - r_.shape[1], cv2.BORDER_CONSTANT, value=(255, 255, 255))
            for r_ in rows]
    cv2.imwrite(str(path), cv2.cvtColor(np.vstack(rows), cv2.COLOR_RGB2BGR))
    print("wrote", path)


def time_say(tmp: Path, voice: str = "espeak") -> None:
    """The whole job for about a minute of speech at 512 px, by stage."""
    from skimage import data
    text = "爸爸打馬，媽媽怕。我們今天去公園散步，天氣很好，大家都很高興。" * 5
    settings = P.Settings(size=512, voice=voice)
    P.speak("你好", voice)  # load the voice first: its start-up is not part of the job
    tracemalloc.start()
    t0 = time.perf_counter()
    face = P.fit_face(data.astronaut(), "astronaut")
    t1 = time.perf_counter()
    P.to_items(text)  # the text stage alone (speak() runs it again)
    t2 = time.perf_counter()
    speech = P.pad_speech(P.speak(text, voice))
    t3 = time.perf_counter()
    timeline = P.animate(speech, settings, 0)
    t4 = time.perf_counter()
    video = P.video_of(face, speech, timeline, settings)
    video.save(tmp / "say.mp4")
    t5 = time.perf_counter()
    peak = tracemalloc.get_traced_memory()[1] / 1e6
    # Rendering alone, on every tenth frame, to split save() into render and encode.
    sample = range(0, video.n_frames, 10)
    t6 = time.perf_counter()
    for i in sample:
        video.frame_at(i / video.fps)
    render_s = (time.perf_counter() - t6) * video.n_frames / len(sample)
    job = (t1 - t0) + (t3 - t2) + (t4 - t3) + (t5 - t4)
    print(f"say: {speech.duration_s:.1f} s of speech, {video.n_frames} frames at 512 px, voice {voice}")
    print(f"  the job: {job:.2f} s = {job / speech.duration_s:.3f} of the audio's duration")
    for name, dt in [("fit face", t1 - t0), ("text", t2 - t1), ("voice (incl. text)", t3 - t2),
                     ("timeline", t4 - t3), ("save (render + encode, overlapped)", t5 - t4),
                     ("  render alone (estimated)", render_s)]:
        print(f"  {name:36s} {dt:8.2f} s")
    print(f"  python heap peak (tracemalloc) {peak:.0f} MB")


def main() -> None:
    cv2.setNumThreads(1)
    warm_up()
    if "--sheet" in sys.argv:
        sheet(ROOT / "docs" / "render_sheet.png")
    from skimage import data
    astro = P.fit_face(data.astronaut(), "astronaut")
    big = np.full((1080, 1920, 3), 200, np.uint8)
    big[:, 420:1500] = cv2.resize(data.astronaut(), (1080, 1080), interpolation=cv2.INTER_CUBIC)
    hd = P.fit_face(big, "astronaut 1080p")
    rows = bench(astro, "512x512") + bench(hd, "1920x1080")
    print(f"{'size':10s} {'method':44s} {'ms/frame':>9s} {'fps':>7s} {'x ours':>7s}  notes")
    base = {}
    for label, method, dt, note in rows:
        base.setdefault(label, dt)
        print(f"{label:10s} {method:44s} {dt * 1e3:9.3f} {1 / dt:7.0f} {dt / base[label]:7.2f}  {note}")
    if "--say" in sys.argv:
        import tempfile
        with tempfile.TemporaryDirectory() as tmp:
            voice = sys.argv[sys.argv.index("--voice") + 1] if "--voice" in sys.argv else "espeak"
            time_say(Path(tmp), voice)


if __name__ == "__main__":
    main()
