"""Bytes on the wire: the per-frame vertex stream, WAV audio, and a look at uploaded images.

The vertex stream is the paper's model-based coding (§1.1.3) made small for a
browser: each frame's vertex offsets from the neutral mask, quantized to a
quarter pixel, differenced frame to frame, laid out vertex by vertex (so each
coordinate's slow curve sits together) and deflated. The browser inflates it
with ``DecompressionStream("deflate")``.

Layout (little endian)::

    "ITWS"  u8 version (1 to 4)  u8 bytes-per-value (1 or 2)  u16 vertices  u32 frames  f32 fps  f32 step_px
    zlib stream of int8/int16 values, index ((vertex * 2 + axis) * frames + frame)

Version 2 adds one channel after the vertices, index (vertices * 2 * frames + frame): how far the
tongue's tip is forward (``FaceView.tongue``, 0 to 1) in steps of :data:`TONGUE_STEP`, differenced like
the offsets, so the page paints the tongue as the video does. Version 3 adds two channels after the
tongue, index ((vertices * 2 + 1 + axis) * frames + frame): where the eyes turn (``FaceView.gaze``, x
towards the image's right and y up, degrees) in steps of :data:`GAZE_STEP`, differenced likewise, so the
page moves the irises as the video does. Version 4 adds two channels after the gaze, index
((vertices * 2 + 3 + axis) * frames + frame): the head's yaw and pitch (``FaceView.head_turn``, degrees)
in steps of :data:`HEAD_STEP`, differenced likewise, so the page's depth test turns the face's depth as
the video's depth order does. Versions 1 (no tongue), 2 (no gaze) and 3 (no head) are still read.
"""

from __future__ import annotations

import io
import struct
import wave
import zlib
from collections.abc import Iterable

import numpy as np

__all__ = ["STREAM_STEP_PX", "TONGUE_STEP", "GAZE_STEP", "HEAD_STEP", "encode_stream", "decode_stream",
           "decode_tongue", "decode_gaze", "decode_head", "wav_bytes", "sniff_image"]

STREAM_STEP_PX = 0.25
TONGUE_STEP = 1 / 64
#: The gaze's quantization step, degrees: a fifth of a pixel of iris travel for a 20 px iris radius; a
#: 20 degree glance fits a one-byte difference.
GAZE_STEP = 0.25
#: The head's yaw and pitch quantization step, degrees: it only orders surfaces in depth, where a sixteenth
#: of a degree moves a vertex 200 px from the pivot a fifth of a pixel.
HEAD_STEP = 1 / 16
#: Each version's channels after the vertices' two: the tongue, then the gaze's two, then the head's two.
_EXTRA = {1: 0, 2: 1, 3: 3, 4: 5}
_MAGIC = b"ITWS"
_HEADER = struct.Struct("<4sBBHIff")


def encode_stream(offsets_px: Iterable[np.ndarray], fps: int, step_px: float = STREAM_STEP_PX,
                  tongue: Iterable[float] | None = None,
                  gaze: Iterable[tuple[float, float]] | None = None,
                  head: Iterable[tuple[float, float]] | None = None) -> bytes:
    """Per-frame (V, 2) offsets in pixels to the compact ``ITWS`` stream.

    With ``tongue`` (one value per frame, 0 to 1) the stream is version 2 and carries it too; with
    ``gaze`` (one ``(x, y)`` in degrees per frame) version 3, carrying the tongue (zeros if not given)
    and the gaze; with ``head`` (one ``(yaw, pitch)`` in degrees per frame) version 4, carrying the
    tongue and the gaze (zeros if not given) and the head.
    """
    frames = [np.asarray(frame, dtype=np.float64) for frame in offsets_px]
    if not frames:
        raise ValueError("no frames to encode")
    quantized = np.round(np.stack(frames) / step_px).astype(np.int32)  # (F, V, 2)
    delta = np.diff(quantized, axis=0, prepend=np.zeros_like(quantized[:1]))
    planar = np.ascontiguousarray(delta.transpose(1, 2, 0)).reshape(-1, len(frames))  # (V * 2, F)
    version = 1
    if gaze is None and head is not None:
        gaze = np.zeros((len(frames), 2))
    if tongue is None and gaze is not None:
        tongue = np.zeros(len(frames))
    if tongue is not None:
        steps = np.round(np.clip(np.asarray(list(tongue), np.float64), 0.0, 1.0) / TONGUE_STEP).astype(np.int32)
        if steps.shape != (len(frames),):
            raise ValueError(f"{steps.size} tongue values for {len(frames)} frames")
        planar = np.vstack([planar, np.diff(steps, prepend=0)[None, :]])
        version = 2
    if gaze is not None:
        turns = np.asarray(list(gaze), np.float64).reshape(-1, 2)
        if len(turns) != len(frames) or not np.isfinite(turns).all():
            raise ValueError(f"{len(turns)} gaze values for {len(frames)} frames")
        steps = np.round(np.clip(turns, -90.0, 90.0) / GAZE_STEP).astype(np.int32).T  # (2, F)
        planar = np.vstack([planar, np.diff(steps, axis=1, prepend=0)])
        version = 3
    if head is not None:
        turns = np.asarray(list(head), np.float64).reshape(-1, 2)
        if len(turns) != len(frames) or not np.isfinite(turns).all():
            raise ValueError(f"{len(turns)} head values for {len(frames)} frames")
        steps = np.round(np.clip(turns, -90.0, 90.0) / HEAD_STEP).astype(np.int32).T  # (2, F)
        planar = np.vstack([planar, np.diff(steps, axis=1, prepend=0)])
        version = 4
    width = 1 if np.abs(planar).max(initial=0) <= 127 else 2
    values = planar.astype("<i1" if width == 1 else "<i2")
    count, vertices = quantized.shape[:2]
    header = _HEADER.pack(_MAGIC, version, width, vertices, count, float(fps), float(step_px))
    return header + zlib.compress(values.tobytes(), 6)


def _channels(data: bytes) -> tuple[int, int, float, float, np.ndarray]:
    """``(version, vertices, fps, step, (channels, F) cumulative values)`` of a stream."""
    magic, version, width, vertices, count, fps, step = _HEADER.unpack_from(data)
    if magic != _MAGIC or version not in _EXTRA:
        raise ValueError("not an ITWS stream")
    raw = np.frombuffer(zlib.decompress(data[_HEADER.size:]), dtype="<i1" if width == 1 else "<i2")
    channels = vertices * 2 + _EXTRA[version]
    return version, vertices, fps, step, np.cumsum(raw.astype(np.int32).reshape(channels, count), axis=1)


def decode_stream(data: bytes) -> tuple[float, np.ndarray]:
    """The inverse of :func:`encode_stream`: ``(fps, (F, V, 2) offsets in pixels)`` (for tests and tools)."""
    _version, vertices, fps, step, values = _channels(data)
    return fps, values[: 2 * vertices].reshape(vertices, 2, -1).transpose(2, 0, 1) * step


def decode_tongue(data: bytes) -> np.ndarray:
    """The tongue of each frame of a stream, ``(F,)`` from 0 to 1 (zeros for a version 1 stream)."""
    version, vertices, _fps, _step, values = _channels(data)
    return values[2 * vertices] * TONGUE_STEP if version >= 2 else np.zeros(values.shape[1])


def decode_gaze(data: bytes) -> np.ndarray:
    """The gaze of each frame of a stream, ``(F, 2)`` degrees (x right, y up; zeros before version 3)."""
    version, vertices, _fps, _step, values = _channels(data)
    at = 2 * vertices + 1
    return values[at:at + 2].T * GAZE_STEP if version >= 3 else np.zeros((values.shape[1], 2))


def decode_head(data: bytes) -> np.ndarray:
    """The head's turn in each frame of a stream, ``(F, 2)`` yaw and pitch in degrees (zeros before version 4)."""
    version, vertices, _fps, _step, values = _channels(data)
    at = 2 * vertices + 3
    return values[at:at + 2].T * HEAD_STEP if version >= 4 else np.zeros((values.shape[1], 2))


def wav_bytes(audio: np.ndarray, sample_rate: int) -> bytes:
    """Mono float samples in [-1, 1] as a 16-bit PCM WAV file."""
    pcm = (np.clip(np.asarray(audio, dtype=np.float32), -1.0, 1.0) * 32767.0).round().astype("<i2")
    buffer = io.BytesIO()
    with wave.open(buffer, "wb") as out:
        out.setnchannels(1)
        out.setsampwidth(2)
        out.setframerate(int(sample_rate))
        out.writeframes(pcm.tobytes())
    return buffer.getvalue()


def _jpeg_size(data: bytes) -> tuple[int, int] | None:
    index = 2
    while index + 9 < len(data):
        if data[index] != 0xFF:
            index += 1
            continue
        marker = data[index + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7 or marker == 0xFF:
            index += 1 if marker == 0xFF else 2
            continue
        (length,) = struct.unpack(">H", data[index + 2:index + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            height, width = struct.unpack(">HH", data[index + 5:index + 9])
            return width, height
        index += 2 + length
    return None


def sniff_image(data: bytes) -> tuple[str, tuple[int, int] | None]:
    """The image format by its first bytes, and its size where the header tells it cheaply.

    Returns ``("", None)`` for anything that is not PNG, JPEG, GIF, WebP or BMP.
    The size is read before decoding, so a small file claiming a huge picture
    (a decompression bomb) is refused without allocating it.
    """
    if data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) >= 24:
        return "png", struct.unpack(">II", data[16:24])
    if data.startswith(b"\xff\xd8\xff"):
        return "jpeg", _jpeg_size(data)
    if data[:6] in (b"GIF87a", b"GIF89a") and len(data) >= 10:
        return "gif", struct.unpack("<HH", data[6:10])
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP" and len(data) >= 30:
        chunk = data[12:16]
        if chunk == b"VP8X":
            width = 1 + int.from_bytes(data[24:27], "little")
            height = 1 + int.from_bytes(data[27:30], "little")
            return "webp", (width, height)
        if chunk == b"VP8 ":
            width, height = struct.unpack("<HH", data[26:30])
            return "webp", (width & 0x3FFF, height & 0x3FFF)
        if chunk == b"VP8L":
            bits = int.from_bytes(data[21:25], "little")
            return "webp", ((bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1)
        return "webp", None
    if data[:2] == b"BM" and len(data) >= 26:
        width, height = struct.unpack("<ii", data[18:26])
        return "bmp", (abs(width), abs(height))
    return "", None
