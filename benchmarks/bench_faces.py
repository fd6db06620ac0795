"""Time finding faces: the whole-image pass alone (the old path) against the multi-scale search.

    python benchmarks/bench_faces.py

The photos are made in memory from scikit-image's astronaut (and matplotlib's Grace Hopper for the
group), shrunk and pasted into grey noisy canvases: a 10,000 x 6,000 photo with one small face, the
issue's 7,000 x 3,000 photo with a 970 px face, a 1,200 x 800 group photo, and the astronaut itself
(512 px, an ordinary portrait, where the search must cost nothing more). The old path is what
``locate_face`` did before: a copy at most 1,280 px long, then ``find_faces``. Median of 5 runs after
one warm-up, old and new in turn, milliseconds; "faces" is how many each found.
"""

from __future__ import annotations

import os
import statistics
import time

import cv2
import numpy as np

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from imagetalk.errors import FaceNotFoundError  # noqa: E402
from imagetalk.face import search  # noqa: E402
from imagetalk.face.landmarks import find_faces  # noqa: E402


def _old_path(image: np.ndarray) -> tuple:
    """The whole-image pass only, as ``locate_face`` ran it before the multi-scale search."""
    height, width = image.shape[:2]
    scale = min(1.0, search.DETECT_MAX_SIDE / max(width, height))
    if scale < 1.0:
        image = cv2.resize(image, (round(width * scale), round(height * scale)), interpolation=cv2.INTER_AREA)
    return find_faces(image)


def _new_path(image: np.ndarray) -> tuple:
    try:
        return search.list_faces(image)
    except FaceNotFoundError:
        return ()


def _canvas(width: int, height: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    small = rng.normal(128, 14, (height // 16 + 1, width // 16 + 1, 3)).clip(0, 255).astype(np.uint8)
    return np.ascontiguousarray(cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR))


def _paste(canvas: np.ndarray, photo: np.ndarray, face_px: float, at: tuple[int, int]) -> None:
    x, y, w, h = find_faces(photo)[0].box_px
    x0, y0 = max(0, int(x - 0.9 * w)), max(0, int(y - 0.9 * h))
    photo = photo[y0:int(y + 1.9 * h), x0:int(x + 1.9 * w)]
    k = face_px / w
    small = cv2.resize(photo, (round(photo.shape[1] * k), round(photo.shape[0] * k)), interpolation=cv2.INTER_AREA)
    left, top = at[0] - round((x - x0) * k), at[1] - round((y - y0) * k)
    canvas[top:top + small.shape[0], left:left + small.shape[1]] = small


def _photos() -> list[tuple[str, np.ndarray]]:
    from matplotlib import cbook
    from skimage import data

    astronaut = data.astronaut()
    with cbook.get_sample_data("grace_hopper.jpg") as handle:
        grace = cv2.cvtColor(cv2.imdecode(np.frombuffer(handle.read(), np.uint8), cv2.IMREAD_COLOR),
                             cv2.COLOR_BGR2RGB)
    huge = _canvas(10000, 6000)
    _paste(huge, astronaut, 120, (7000, 2400))
    wide = _canvas(7000, 3000, seed=1)
    _paste(wide, astronaut, 970, (4700, 900))
    group = _canvas(1200, 800, seed=2)
    _paste(group, astronaut, 150, (800, 200))
    _paste(group, grace, 100, (150, 300))
    return [("10000x6000, one 120 px face", huge), ("7000x3000, one 970 px face", wide),
            ("1200x800 group, 150 + 100 px", group), ("512x512 astronaut (portrait)", astronaut)]


def _timed(old, new, repeat: int = 5) -> tuple[float, int, float, int]:
    """Medians of ``old`` and ``new``, run in turn (so that a change in the machine's load hits both alike)."""
    found_old, found_new = len(old()), len(new())  # warm-up (and the models loaded)
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeat):
        for run, spent in ((old, times[0]), (new, times[1])):
            start = time.perf_counter()
            run()
            spent.append((time.perf_counter() - start) * 1000)
    return statistics.median(times[0]), found_old, statistics.median(times[1]), found_new


def main() -> None:
    print(f"{'photo':<32} {'old ms':>8} {'faces':>5} {'new ms':>8} {'faces':>5} {'new/old':>8}")
    for name, image in _photos():
        old_ms, old_found, new_ms, new_found = _timed(lambda image=image: _old_path(image),
                                                      lambda image=image: _new_path(image))
        print(f"{name:<32} {old_ms:>8.1f} {old_found:>5} {new_ms:>8.1f} {new_found:>5} {new_ms / old_ms:>8.2f}")
    print(f"load average: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
