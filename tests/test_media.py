"""Reading every kind of picture a user may give, and writing MP4 files atomically."""

from __future__ import annotations

import av
import cv2
import numpy as np
import pytest

from imagetalk.errors import ImageInputError, OutputError
from imagetalk.media.image import load_image
from imagetalk.media.video import frame_count, write_mp4


def test_rgba_is_composited_on_white(tmp_path):
    pixels = np.zeros((40, 40, 4), np.uint8)
    pixels[:20, :, :3] = (0, 0, 255)  # BGR red, opaque
    pixels[:20, :, 3] = 255
    path = tmp_path / "alpha.png"
    cv2.imwrite(str(path), pixels)
    image = load_image(path)
    assert image.shape == (40, 40, 3)
    assert tuple(image[5, 5]) == (255, 0, 0)  # RGB red
    assert tuple(image[30, 5]) == (255, 255, 255)  # transparent becomes white


def test_grey_and_16_bit_images(tmp_path):
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), np.full((32, 48), 100, np.uint8))
    assert load_image(grey).shape == (32, 48, 3)
    deep = tmp_path / "deep.png"
    cv2.imwrite(str(deep), np.full((32, 32, 3), 65535, np.uint16))
    image = load_image(deep)
    assert image.dtype == np.uint8 and image.max() == 255


def test_gif_first_frame(tmp_path):
    path = tmp_path / "face.gif"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("gif", rate=5)
        stream.width, stream.height, stream.pix_fmt = 64, 64, "rgb8"
        for value in (30, 200):
            frame = av.VideoFrame.from_ndarray(np.full((64, 64, 3), value, np.uint8), format="rgb24")
            container.mux(stream.encode(frame))
        container.mux(stream.encode(None))
    image = load_image(path)
    assert image.shape == (64, 64, 3) and image.mean() < 100


def test_tiny_image_is_refused(tmp_path):
    path = tmp_path / "dot.png"
    cv2.imwrite(str(path), np.zeros((1, 1, 3), np.uint8))
    with pytest.raises(ImageInputError, match="only 1x1"):
        load_image(path)


def test_mp4_streams_last_the_same(tmp_path):
    fps, rate = 25, 22050
    audio = np.sin(np.linspace(0, 400, int(1.3 * rate))).astype(np.float32) * 0.3
    n = frame_count(1.3, fps)
    frames = (np.full((64, 96, 3), i * 7 % 255, np.uint8) for i in range(n))
    out = write_mp4(tmp_path / "t.mp4", frames, n, fps, audio, rate)
    with av.open(str(out)) as container:
        video_frames = sum(1 for _ in container.decode(video=0))
    with av.open(str(out)) as container:
        samples = sum(f.samples for f in container.decode(audio=0))
    assert video_frames == n
    assert abs(video_frames / fps - samples / rate) <= 1 / fps


def test_failed_encode_leaves_nothing(tmp_path):
    def frames():
        yield np.zeros((64, 64, 3), np.uint8)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_mp4(tmp_path / "x.mp4", frames(), 10, 10, np.zeros(1000, np.float32), 8000)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(OutputError, match="does not exist"):
        write_mp4(tmp_path / "no" / "x.mp4", iter([]), 1, 10, np.zeros(10, np.float32), 8000)
