"""Reading the user's picture: a still image or a frame of a video clip.

The paper takes faces from photographs, video clips and drawings. Still
images go through OpenCV (which applies EXIF orientation); phone photos (HEIC,
AVIF) through Pillow and pillow-heif (``phone.py``, the ``heic`` extra); anything
else OpenCV cannot read, such as GIF, WebP animations and video files, goes
through PyAV.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import av
import cv2
import numpy as np

from imagetalk.errors import ImageInputError, OutputError
from imagetalk.files import atomic_path
from imagetalk.media.phone import decode_phone_photo, phone_format

__all__ = ["load_image", "video_frames", "is_video", "to_rgb8", "write_png"]

_VIDEO_SUFFIXES = {".mp4", ".mov", ".mkv", ".avi", ".webm", ".m4v", ".mpg", ".mpeg", ".gif", ".flv", ".wmv"}
_FIX = "give a PNG or JPEG photo, drawing or painting of a face"


def is_video(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a video (or animated image) by its suffix."""
    return Path(path).suffix.lower() in _VIDEO_SUFFIXES


def to_rgb8(pixels: np.ndarray) -> np.ndarray:
    """Any decoded image as 8-bit RGB; transparency is composited on white.

    Parameters
    ----------
    pixels : array
        HxW grey, HxWx3 BGR or HxWx4 BGRA, 8 or 16 bits, as OpenCV decodes.

    Returns
    -------
    (H, W, 3) uint8 array, RGB
    """
    if pixels.dtype == np.uint16:
        pixels = (pixels / 257.0 + 0.5).astype(np.uint8)
    elif pixels.dtype != np.uint8:
        scaled = np.clip(pixels.astype(np.float64), 0, 1 if pixels.dtype.kind == "f" else 255)
        pixels = (scaled * (255 if pixels.dtype.kind == "f" else 1) + 0.5).astype(np.uint8)
    if pixels.ndim == 2:
        return cv2.cvtColor(pixels, cv2.COLOR_GRAY2RGB)
    if pixels.shape[2] == 4:
        alpha = pixels[:, :, 3:4].astype(np.float32) / 255.0
        colour = pixels[:, :, :3].astype(np.float32)
        pixels = (colour * alpha + 255.0 * (1.0 - alpha) + 0.5).astype(np.uint8)
    return cv2.cvtColor(np.ascontiguousarray(pixels[:, :, :3]), cv2.COLOR_BGR2RGB)


def _check_size(image: np.ndarray, name: str) -> np.ndarray:
    height, width = image.shape[:2]
    if min(height, width) < 16:
        raise ImageInputError(f"image {name!r} is only {width}x{height} pixels; {_FIX} at least 64 pixels wide")
    return image


#: Pictures are animated at most this size (long side): beyond it a frame costs memory and time, not detail.
MAX_SIDE_PX = 4096


def _limit(image: np.ndarray) -> np.ndarray:
    """A copy no larger than :data:`MAX_SIDE_PX` on its long side (a 10,000 px photo would need gigabytes)."""
    side = max(image.shape[:2])
    if side <= MAX_SIDE_PX:
        return image
    scale = MAX_SIDE_PX / side
    return cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    """Width and height from a JPEG's frame header, without decoding it."""
    position = 2
    while position + 9 < len(data) and data[position] == 0xFF:
        marker = data[position + 1]
        length = int.from_bytes(data[position + 2:position + 4], "big")
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            height = int.from_bytes(data[position + 5:position + 7], "big")
            width = int.from_bytes(data[position + 7:position + 9], "big")
            return width, height
        position += 2 + length
    return None


def _jpeg_reduction(data: bytes) -> int | None:
    """For a huge JPEG, the decoder flag that shrinks it while decoding (never below :data:`MAX_SIDE_PX`)."""
    size = _jpeg_size(data) if data[:2] == b"\xff\xd8" else None
    if size is None:
        return None
    side = max(size)
    for factor, flag in ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4),
                         (2, cv2.IMREAD_REDUCED_COLOR_2)):
        if side / factor >= MAX_SIDE_PX:
            return flag
    return None


def _may_have_alpha(data: bytes) -> bool:
    """Whether a file may carry transparency, judged from its header (JPEG never; PNG by its colour type)."""
    if data[:2] == b"\xff\xd8":
        return False
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 25:
        colour_type = data[25]
        return colour_type in (4, 6) or (colour_type == 3 and b"tRNS" in data[:65536])
    return True


def load_image(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a still image as RGB.

    Parameters
    ----------
    path : path-like
        PNG, JPEG, BMP, TIFF, WebP ...; HEIC and AVIF with the ``heic`` extra
        (told by their header, not their name). 16-bit, grey, palette and
        transparent images are converted. EXIF orientation (and HEIF's
        rotation and mirror boxes) is honoured. Pictures larger than
        :data:`MAX_SIDE_PX` are shrunk to it.

    Returns
    -------
    (H, W, 3) uint8 array, RGB

    Raises
    ------
    ImageInputError
        If the file is missing, empty, truncated or not an image, or is a
        HEIC or AVIF photo and the ``heic`` extra is not installed.
    """
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise ImageInputError(f"image {name!r} does not exist; check the path") from None
    except IsADirectoryError:
        raise ImageInputError(f"{name!r} is a folder, not an image; {_FIX}") from None
    except OSError as error:
        raise ImageInputError(f"image {name!r} cannot be read ({error.strerror}); check its permissions") from None
    if not data:
        raise ImageInputError(f"image {name!r} is empty; {_FIX}")
    phone = phone_format(data)
    if phone is not None:
        return _check_size(to_rgb8(_limit(decode_phone_photo(data, phone, name))), name)
    # OpenCV decodes half a JPEG without complaint (the rest comes out grey): check its end marker.
    if data[:2] == b"\xff\xd8" and not data.rstrip(b"\0\r\n ").endswith(b"\xff\xd9"):
        raise ImageInputError(f"{name!r} is a truncated JPEG; {_FIX}")
    buffer = np.frombuffer(data, dtype=np.uint8)
    # A JPEG has no transparency: decode it once, with IMREAD_COLOR, which applies the EXIF orientation.
    # Decoding a huge photo twice would hold two full copies at once.
    raw = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED) if _may_have_alpha(data) else None
    if raw is None:
        oriented = cv2.imdecode(buffer, _jpeg_reduction(data) or cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH)
        if oriented is not None:
            return _check_size(to_rgb8(_limit(oriented)), name)
        # GIF and other formats OpenCV lacks: take the first frame through FFmpeg.
        try:
            return _check_size(_limit(next(frame for _, frame in video_frames(path))), name)
        except (ImageInputError, StopIteration):
            raise ImageInputError(f"{name!r} is not an image OpenCV or FFmpeg can decode (corrupt, truncated or "
                                  f"another kind of file); {_FIX}") from None
    if raw.ndim == 3 and raw.shape[2] == 4:
        image = to_rgb8(_limit(raw))
    else:
        # Decode again with IMREAD_COLOR, which applies the EXIF orientation.
        flags = cv2.IMREAD_COLOR | (cv2.IMREAD_ANYDEPTH if raw.dtype == np.uint16 else 0)
        del raw
        image = to_rgb8(_limit(cv2.imdecode(buffer, flags)))
    return _check_size(image, name)


def video_frames(path: str | os.PathLike[str], start_s: float = 0.0) -> Iterator[tuple[float, np.ndarray]]:
    """Decode frames of a video or animated image, from ``start_s`` on.

    Parameters
    ----------
    path : path-like
        Any container FFmpeg reads.
    start_s : float
        Skip frames before this time.

    Yields
    ------
    (float, (H, W, 3) uint8 array)
        Each frame's time in seconds and its RGB pixels.

    Raises
    ------
    ImageInputError
        If the file cannot be opened or has no video stream.
    """
    name = str(path)
    if not Path(path).exists():
        raise ImageInputError(f"video {name!r} does not exist; check the path")
    try:
        container = av.open(str(path))
    except (av.FFmpegError, OSError, UnicodeDecodeError) as error:
        raise ImageInputError(f"{name!r} cannot be decoded as an image or video ({error}); {_FIX}") from None
    with container:
        if not container.streams.video:
            raise ImageInputError(f"{name!r} has no pictures in it; {_FIX}")
        stream = container.streams.video[0]
        try:
            for frame in container.decode(stream):
                time_s = float(frame.time) if frame.time is not None else 0.0
                if time_s + 1e-6 >= start_s:
                    yield time_s, frame.to_ndarray(format="rgb24")
        except av.FFmpegError as error:
            raise ImageInputError(f"{name!r} is damaged ({error}); {_FIX}") from None


def write_png(path: str | os.PathLike[str], image: np.ndarray) -> None:
    """Write an RGB image as PNG, atomically (a temporary file, then a rename)."""
    target = Path(path)
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OutputError(f"cannot encode {str(target)!r} as PNG")
    with atomic_path(target) as temp:
        temp.write_bytes(encoded.tobytes())
