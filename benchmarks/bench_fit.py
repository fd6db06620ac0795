"""Time fitting the Talk Mask, after start-up, against baselines.

    python benchmarks/bench_fit.py

For each example image: the detector and landmark model alone (find_faces),
the automatic fit (locate_face + fit_to_landmarks), the mask geometry alone
(fit_to_landmarks), and cv2.resize of the image to half size as a yardstick.
Median of repeated runs, milliseconds.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from imagetalk.face.landmarks import find_faces  # noqa: E402
from imagetalk.face.mask import fit_image, fit_to_landmarks, load_talk_mask, locate_face  # noqa: E402

FACES = Path(__file__).resolve().parents[2] / "shared" / "data" / "faces"


def _ms(run, repeat: int = 15) -> float:
    run()  # warm caches
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def main() -> None:
    from skimage import data

    from imagetalk.media.image import load_image

    images = [("astronaut", data.astronaut())]
    images += [(p.stem[:14], load_image(p)) for p in sorted(FACES.glob("*.png"))]
    big = np.full((4000, 8000, 3), 128, np.uint8)
    big[:, 2000:6000] = cv2.resize(data.astronaut(), (4000, 4000))
    images.append(("8000x4000", big))
    mask = load_talk_mask()
    print(f"{'image':<15}{'size':>11}{'resize/2':>10}{'detector':>10}{'fit':>8}{'geometry':>10}{'fit/det':>9}")
    for name, image in images:
        h, w = image.shape[:2]
        resize = _ms(lambda: cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA))
        small = image if max(h, w) <= 1280 else None
        detector = _ms(lambda: find_faces(small)) if small is not None else float("nan")
        fit = _ms(lambda: fit_image(mask, image))
        landmarks = locate_face(image)
        geometry = _ms(lambda: fit_to_landmarks(mask, landmarks, (w, h)), repeat=50)
        print(f"{name:<15}{f'{w}x{h}':>11}{resize:>10.2f}{detector:>10.2f}{fit:>8.2f}{geometry:>10.2f}"
              f"{fit / detector if detector == detector else float('nan'):>9.2f}")


if __name__ == "__main__":
    main()
