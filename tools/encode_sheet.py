"""Mouth and eye crops at 2x of MP4 frames: as drawn, encoded with plain crf 18 ``veryfast``, with the MP4's settings.

    python tools/encode_sheet.py [-o docs/encode_sheet.png]

Issue 21 changed how the frames are encoded: their RGB to 4:2:0 conversion moved from FFmpeg's swscale to
OpenCV (``imagetalk.media.video._video_frame``), and x264's ``veryfast`` searches less (``me=dia``,
``subme=1``, ``partitions=none``: ``imagetalk.media.formats``). The sheet shows, for photos and drawings,
one open-mouth frame of a short sentence: the frame as drawn, then decoded from an MP4 made with x264's
plain ``veryfast`` at crf 18 after swscale (what the MP4s were before issue 21), then with the MP4's
settings now, with the luma PSNR of each against the drawn frame. Look at it after changing how frames
are encoded.
"""

from __future__ import annotations

import argparse
import io
import os
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

ROOT = Path(__file__).resolve().parents[1]
FACES = [ROOT / "tests" / "data" / "photos" / "woman_grid_brbk7n.jpg",
         ROOT / "tests" / "data" / "photos" / "smile_teeth_biden.jpg",
         ROOT / "src" / "imagetalk" / "data" / "faces" / "demo_face.png",
         ROOT.parent / "shared" / "data" / "faces" / "head1.png"]
TEXT = "爸爸打馬，媽媽怕。"
CELL = 240  # pixels of a cell: a 120 px crop at 2x


def _encoded(frames: list[np.ndarray], before: bool) -> list[np.ndarray]:
    """``frames`` through an in-memory MP4 and back: as the MP4s were made before issue 21, or as they are now."""
    import av

    from imagetalk.media.formats import FORMATS
    from imagetalk.media.video import _video_frame

    options = {"crf": "18", "preset": "veryfast"} if before else dict(FORMATS[".mp4"].options)
    buffer = io.BytesIO()
    with av.open(buffer, "w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=30, options=options)
        stream.height, stream.width = frames[0].shape[:2]
        stream.pix_fmt = "yuv420p"
        for index, rgb in enumerate(frames):
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24") if before else _video_frame(rgb, "yuv420p")
            frame.pts, frame.time_base = index, Fraction(1, 30)
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    buffer.seek(0)
    with av.open(buffer) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    luma = np.array([0.299, 0.587, 0.114])
    error = float(np.mean((a @ luma - b @ luma) ** 2))
    return 99.0 if error == 0 else 10 * np.log10(255.0**2 / error)


def _crop(frame: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The ``CELL / 2`` pixels square round ``centre``, at exactly 2x (edges repeated past the frame)."""
    half = CELL // 4
    x, y = int(centre[0]), int(centre[1])
    padded = cv2.copyMakeBorder(frame, half, half, half, half, cv2.BORDER_REPLICATE)
    return cv2.resize(padded[y : y + 2 * half, x : x + 2 * half], None, fx=2, fy=2,
                      interpolation=cv2.INTER_NEAREST)


def row_for(path: Path) -> np.ndarray:
    """One face's row: the mouth, then the right eye, each drawn, encoded as before, as now, labelled."""
    from imagetalk import pipeline
    from imagetalk.face.mask import load_talk_mask

    settings = pipeline.Settings(voice="espeak", size=512, fps=30)
    face = pipeline.fit_face(pipeline.read_face(path)[0], path.name)
    speech = pipeline.speak_padded(TEXT, "espeak")
    video = pipeline.video_of(face, speech, pipeline.animate(speech, settings, 0), settings)
    poses = [video.pose_at(i / 30) for i in range(video.n_frames)]
    drawn = [video.frame_at(i / 30).copy() for i in range(video.n_frames)]
    index = int(np.argmax([video.view.lip_gap_px(pose) for pose in poses]))  # the widest open mouth
    versions = [("drawn", drawn[index])]
    for name, before in (("before", True), ("now", False)):
        frame = _encoded(drawn, before)[index]
        versions.append((f"{name} {_psnr(frame.astype(float), drawn[index].astype(float)):.1f} dB", frame))
    groups = load_talk_mask().groups
    out_vertices = video.view.renderer.to_output(poses[index])
    mouth = out_vertices[list(groups["outer_lip_upper"]) + list(groups["outer_lip_lower"])].mean(axis=0)
    eye = out_vertices[list(groups["right_eye_upper"]) + list(groups["right_eye_lower"])].mean(axis=0)
    cells = []
    for centre in (mouth, eye):
        for label, frame in versions:
            cell = _crop(frame, centre)
            cv2.putText(cell, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(cell, label, (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1, cv2.LINE_AA)
            cells.append(cell)
    return np.concatenate(cells, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(ROOT / "docs" / "encode_sheet.png"))
    args = parser.parse_args()
    rows = [row_for(path) for path in FACES if path.is_file()]
    sheet = np.concatenate(rows, axis=0)
    cv2.imwrite(args.output, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.output}: {len(rows)} rows")


if __name__ == "__main__":
    main()
