"""Render every mouth shape, a half blink and every emotion on the example faces.

    python tools/contact_sheet.py [-o docs/contact_sheet.png] [--crop]

One row per face (skimage's astronaut, matplotlib's Grace Hopper when
matplotlib is installed, and the drawings in ../shared/data/faces), one
column per expression. Mouth shapes go through ``imagetalk.pipeline.FaceView``
with a one-key timeline, exactly as a video frame would; the blink and the
emotions, which the timeline cannot name, are posed directly with
``expression_to_image`` and drawn with ``MeshWarper`` (plus the same mouth
fill). Each cell is cropped round the face, so the lips are big enough to
judge. Look at the sheet after changing tools/build_talk_mask.py.
"""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

ROOT = Path(__file__).resolve().parents[1]
FACES = ROOT.parent / "shared" / "data" / "faces"
MOUTHS = ("rest", "semi_neutral", "closed", "lip_teeth", "teeth", "teeth_forward", "open", "mid", "spread",
          "round", "round_close")
OTHERS = ("blink", "happy", "sad", "anger", "horror", "surprise")
CELL = 150


def example_faces() -> list[tuple[str, np.ndarray]]:
    """(name, RGB image) of every example face that is available here."""
    from skimage import data

    from imagetalk.media.image import load_image

    faces = [("astronaut", data.astronaut())]
    try:
        from matplotlib import cbook

        with cbook.get_sample_data("grace_hopper.jpg") as handle:
            buffer = np.frombuffer(handle.read(), np.uint8)
        faces.append(("grace_hopper", cv2.cvtColor(cv2.imdecode(buffer, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)))
    except (ImportError, OSError):
        logging.warning("matplotlib is not installed: no Grace Hopper row")
    for path in sorted(FACES.glob("*.png")):
        faces.append((path.stem, load_image(path)))
    return faces


def _cell(face, label: str) -> np.ndarray:
    """One frame drawn by the real renderer: a mouth shape held, a half-closed blink, or an emotion."""
    from imagetalk import pipeline
    from imagetalk.animate.life import LifeSettings
    from imagetalk.types import EmotionSegment, MouthKey, Timeline

    still = pipeline.Settings(life=LifeSettings(blink=False, head=0.0, jitter_px=0.0))
    if label in MOUTHS:
        timeline = Timeline(1.0, (MouthKey(0.0, label),))
    elif label == "blink":
        # A blink starting at 0.47 s is half closed at 0.5 s (its lids close in 60 ms).
        timeline = Timeline(1.0, (MouthKey(0.0, "rest"),), blinks_s=(0.47,))
    else:
        timeline = Timeline(1.0, (MouthKey(0.0, "rest"),), emotions=(EmotionSegment(-1.0, 2.0, label, 1.0),))
    return pipeline.FaceView.of(face, still.size).frame(timeline, 0.5)


def render_row(name: str, image: np.ndarray) -> tuple[np.ndarray, str]:
    """One row of cells for one face, and how it was fitted."""
    from imagetalk.errors import FaceNotFoundError
    from imagetalk.face.mask import fit_image, load_talk_mask
    from imagetalk.pipeline import Face

    generic = load_talk_mask()
    height, width = image.shape[:2]
    image = np.ascontiguousarray(image[: height - height % 2, : width - width % 2])
    try:
        fitted = fit_image(generic, image, name=name)
    except FaceNotFoundError:
        return np.zeros((CELL, CELL, 3), np.uint8), "no face"
    face = Face(image, fitted)
    # A square crop round the face box, with a margin, for every cell of the row.
    x0, y0 = fitted.base_norm[0] * image.shape[1], fitted.base_norm[1] * image.shape[0]
    w, h = fitted.size_norm[0] * image.shape[1], fitted.size_norm[1] * image.shape[0]
    side = 1.25 * max(w, h)
    cx, cy = x0 + w / 2, y0 + h / 2 + 0.05 * h
    box = np.array([cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2])
    cells = []
    for label in MOUTHS + OTHERS:
        frame = _cell(face, label)
        crop = _crop(frame, box)
        cv2.putText(crop, label, (3, CELL - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA)
        cells.append(crop)
    return np.hstack(cells), fitted.source


def _crop(frame: np.ndarray, box: np.ndarray) -> np.ndarray:
    x0, y0, x1, y1 = box
    scale = CELL / (x1 - x0)
    affine = np.array([[scale, 0, -x0 * scale], [0, scale, -y0 * scale]])
    return cv2.warpAffine(frame, affine, (CELL, CELL), flags=cv2.INTER_AREA, borderMode=cv2.BORDER_REPLICATE)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(ROOT / "docs" / "contact_sheet.png"))
    parser.add_argument("--only", help="render only the face with this name")
    args = parser.parse_args()
    rows = []
    for name, image in example_faces():
        if args.only and name != args.only:
            continue
        row, source = render_row(name, image)
        label = np.zeros((CELL, 110, 3), np.uint8)
        cv2.putText(label, name[:14], (3, 70), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.putText(label, source, (3, 90), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (180, 180, 180), 1, cv2.LINE_AA)
        row = np.hstack([label, row]) if row.shape[1] > CELL else np.hstack(
            [label, row, np.zeros((CELL, CELL * (len(MOUTHS) + len(OTHERS) - 1), 3), np.uint8)])
        rows.append(row)
        print(f"{name}: {source}")
    sheet = np.vstack(rows)
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(args.output, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.output} ({sheet.shape[1]}x{sheet.shape[0]})")


if __name__ == "__main__":
    main()
