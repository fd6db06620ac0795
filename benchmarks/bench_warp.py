"""Benchmark the mesh warp on one CPU core.

Builds a synthetic Talk-Mask-like mesh (face contour, eyes, brows, nose, lips,
a guard ring of fixed vertices and the image border; Delaunay-triangulated with
``cv2.Subdiv2D``), animates a talking mouth (lips part, jaw drops) and prints
ms/frame and fps for

* ``MeshWarper.warp`` into a reused buffer (``incremental=True``) and into a new array,
* the baseline: one ``cv2.remap`` over the whole frame with precomputed fixed-point maps,
* a naive loop: per-triangle ``cv2.warpAffine`` of the bounding box plus a mask copy.

Run: ``python benchmarks/bench_warp.py``
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from imagetalk.render.warp import MeshWarper, warm_up


def synthetic_face(w: int, h: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertices, triangles, a per-vertex "mouth weight" and "jaw weight" for a face at image centre."""
    cx, cy = w * 0.5, h * 0.5
    fs = 0.42 * min(w, h)  # face half-height in px
    pts, mouth_w, jaw_w = [], [], []

    def add(p, m=0.0, j=0.0):
        pts.append(p)
        mouth_w.append(m)
        jaw_w.append(j)

    def ellipse(ex, ey, rx, ry, n, lo=0.0, hi=2 * np.pi, m=None, j=None, end=False):
        for a in np.linspace(lo, hi, n, endpoint=end):
            y = ey + ry * np.sin(a)
            jw = j(a) if j else 0.0
            add((ex + rx * np.cos(a), y), m(a) if m else 0.0, jw)

    # Face contour; the lower half follows the jaw.
    ellipse(cx, cy, fs * 0.72, fs, 36, j=lambda a: max(np.sin(a) - 0.6, 0.0) * 2.5)
    ellipse(cx, cy, fs * 0.55, fs * 0.8, 24, j=lambda a: max(np.sin(a) - 0.6, 0.0) * 1.5)
    for side in (-1, 1):  # eyes and brows
        ellipse(cx + side * fs * 0.3, cy - fs * 0.2, fs * 0.14, fs * 0.06, 8)
        ellipse(cx + side * fs * 0.3, cy - fs * 0.36, fs * 0.17, fs * 0.04, 5, np.pi, 2 * np.pi, end=True)
    for t in np.linspace(0, 1, 5):  # nose
        add((cx, cy - fs * 0.15 + t * fs * 0.3))
    ellipse(cx, cy + fs * 0.15, fs * 0.12, fs * 0.05, 8, 0, np.pi, end=True)
    my = cy + fs * 0.45
    # Outer lips (m: +1 lower lip moves down, -0.3 upper lip moves up), inner lips.
    ellipse(
        cx,
        my,
        fs * 0.28,
        fs * 0.12,
        16,
        m=lambda a: 1.0 if np.sin(a) > 0.1 else -0.3 * (np.sin(a) < -0.1),
        j=lambda a: 0.8 * max(np.sin(a), 0.0),
    )
    ellipse(
        cx,
        my,
        fs * 0.2,
        fs * 0.03,
        12,
        m=lambda a: 1.0 if np.sin(a) > 0.1 else -0.3 * (np.sin(a) < -0.1),
        j=lambda a: 0.8 * max(np.sin(a), 0.0),
    )
    ellipse(cx, my + fs * 0.3, fs * 0.2, fs * 0.1, 8, j=lambda a: 0.9)  # chin
    # Cheeks: a sparse fill between features.
    for gx in (-0.45, 0.45):
        for gy in np.linspace(-0.05, 0.6, 4):
            add((cx + gx * fs, cy + gy * fs))
    # Guard ring (fixed) and image border (fixed, partly outside the image).
    ellipse(cx, cy, fs * 0.95, fs * 1.18, 20)
    for t in np.linspace(0, 1, 5, endpoint=False):
        for p in ((t * w, -2), (w + 2, t * h), (w - t * w, h + 2), (-2, h - t * h)):
            add(p)
    verts = np.array(pts, np.float64)
    sub = cv2.Subdiv2D((-10, -10, w + 20, h + 20))
    for p in verts:
        sub.insert((float(p[0]), float(p[1])))
    tri_list = sub.getTriangleList().reshape(-1, 3, 2)
    # Map triangle corners back to vertex ids (Subdiv2D returns coordinates).
    tris = []
    for tri in tri_list:
        d = np.linalg.norm(verts[None, :, :] - tri[:, None, :], axis=2)
        ids = d.argmin(axis=1)
        if (d[np.arange(3), ids] < 1e-3).all():
            tris.append(ids)
    return verts, np.array(tris), np.array(mouth_w), np.array(jaw_w)


def face_image(w: int, h: int) -> np.ndarray:
    """A textured stand-in for a portrait (content does not affect the timings)."""
    rng = np.random.default_rng(0)
    small = rng.integers(0, 256, (h // 8 + 1, w // 8 + 1, 3), dtype=np.uint8)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)


def frames(verts, mouth_w, jaw_w, fs, n=120):
    """A talking sequence: the mouth opens and closes at syllable rate."""
    for i in range(n):
        opening = 0.5 - 0.5 * np.cos(i / n * 2 * np.pi * 6)
        tgt = verts.copy()
        tgt[:, 1] += mouth_w * opening * 0.06 * fs + jaw_w * opening * 0.08 * fs
        yield tgt


def naive_warp(img, src, tgt, tris, out):
    """Tutorial-style warp: per triangle, warpAffine its bounding box and copy through a mask."""
    out[...] = img
    h, w = img.shape[:2]
    for t in tris:
        s = src[t].astype(np.float32)
        d = tgt[t].astype(np.float32)
        x, y, bw, bh = cv2.boundingRect(d)
        x0, y0 = max(x, 0), max(y, 0)
        x1, y1 = min(x + bw, w), min(y + bh, h)
        if x1 <= x0 or y1 <= y0:
            continue
        m = cv2.getAffineTransform(s, d - np.float32([x0, y0]))
        patch = cv2.warpAffine(
            img, m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, np.round(d - (x0, y0)).astype(np.int32), 1)
        cv2.copyTo(patch, mask, out[y0:y1, x0:x1])
    return out


def timeit(fn, targets, repeat=3):
    """Best-of-``repeat`` mean ms per frame over the sequence."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for tgt in targets:
            fn(tgt)
        best = min(best, (time.perf_counter() - t0) / len(targets) * 1e3)
    return best


def bench_size(w: int, h: int) -> list[tuple[str, str, float, float, str]]:
    """Table rows for one frame size."""
    rows = []
    img = face_image(w, h)
    verts, tris, mouth_w, jaw_w = synthetic_face(w, h)
    fs = 0.42 * min(w, h)
    targets = list(frames(verts, mouth_w, jaw_w, fs))
    warper = MeshWarper(img, verts, tris)
    buf = np.empty_like(img)
    warper.warp(targets[0])
    areas = []
    for tgt in targets:
        warper.warp(tgt, out=buf, incremental=True)
        if warper.last_box:
            x0, y0, x1, y1 = warper.last_box
            areas.append((x1 - x0) * (y1 - y0) / (w * h))
    ours_inc = timeit(lambda t: warper.warp(t, out=buf, incremental=True), targets)
    ours_new = timeit(lambda t: warper.warp(t), targets)

    # Baseline: a full-frame remap with maps computed beforehand.
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    m1, m2 = cv2.convertMaps(gx + 0.3, gy + 0.7, cv2.CV_16SC2)
    dst = np.empty_like(img)
    remap_ms = timeit(
        lambda t: cv2.remap(img, m1, m2, cv2.INTER_LINEAR, dst=dst, borderMode=cv2.BORDER_REPLICATE),
        targets,
    )
    naive_ms = timeit(lambda t: naive_warp(img, verts, t, tris, dst), targets[:30], repeat=1)
    size = f"{w}x{h}"
    label = f"{len(verts)} v / {len(tris)} tri, box {100 * np.mean(areas):.0f}% of frame"
    rows.append((size, "MeshWarper.warp(out=buf, incremental)", ours_inc, ours_inc, label))
    rows.append((size, "MeshWarper.warp() new array", ours_new, ours_inc, ""))
    rows.append((size, "cv2.remap full frame, precomputed maps", remap_ms, ours_inc, ""))
    rows.append((size, "naive warpAffine+mask per triangle", naive_ms, ours_inc, ""))
    return rows


def main() -> None:
    cv2.setNumThreads(1)  # one CPU core: the target machine's budget
    warm_up()
    rows = bench_size(512, 512) + bench_size(1920, 1080)

    print(f"{'size':<10} {'method':<42} {'ms/frame':>9} {'fps':>8} {'x ours':>7}  notes")
    for size, name, ms, ref, note in rows:
        print(f"{size:<10} {name:<42} {ms:9.3f} {1e3 / ms:8.0f} {ms / ref:7.2f}  {note}")


if __name__ == "__main__":
    main()
