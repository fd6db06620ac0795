"""Writing the talking face as a folder: ``frame_000001.png`` ... and ``speech.wav``.

For editing frame by frame or feeding another tool. The folder is filled under a
temporary name and renamed into place by :func:`imagetalk.media.video.write_video`.
"""

from __future__ import annotations

import wave
from pathlib import Path

import cv2
import numpy as np

from imagetalk.errors import OutputError
from imagetalk.files import release_pages
from imagetalk.media.formats import FRAME_NAME, SOUND_NAME

__all__ = ["FolderSink"]

_WAV_CHUNK = 65536  # samples converted to 16-bit at a time


class FolderSink:
    """PNG frames as they come (on the encoder thread: zlib releases the GIL), the WAV at the end.

    The WAV holds 16-bit mono PCM at the voice's rate, cut or padded with
    silence to the frames' length, so it lasts exactly as long as they do;
    it is written in chunks, and a track mapped from a spool is released
    behind the reader, so memory does not grow with its length. ``frames``
    is set to the frame count before :meth:`finish`.
    """

    def __init__(self, folder: Path, samples: np.ndarray, fps: int, sample_rate: int) -> None:
        self._folder = folder
        self._samples = samples
        self._fps = fps
        self._rate = sample_rate
        self.frames = 0

    def __enter__(self) -> FolderSink:
        return self

    def __exit__(self, *_exc: object) -> None:
        pass

    def prepare(self, index: int, rgb: np.ndarray) -> np.ndarray:
        """The frame as :meth:`add` takes it: unchanged (PNG encodes it on the encoder's thread)."""
        return rgb

    def add(self, index: int, rgb: np.ndarray) -> None:
        """Write frame ``index`` (0-based) as ``frame_{index + 1:06d}.png``."""
        ok, encoded = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            raise OutputError(f"cannot encode frame {index + 1} as PNG")
        (self._folder / FRAME_NAME.format(index + 1)).write_bytes(encoded.tobytes())

    def finish(self, complete: bool) -> None:
        """Write the sound track (not after an interruption: the folder is thrown away)."""
        if not complete:
            return
        total = round(self.frames * self._rate / self._fps)
        with wave.open(str(self._folder / SOUND_NAME), "wb") as sound:
            sound.setnchannels(1)
            sound.setsampwidth(2)
            sound.setframerate(self._rate)
            for start in range(0, total, _WAV_CHUNK):
                chunk = np.zeros(min(_WAV_CHUNK, total - start), np.float32)
                piece = self._samples[start:start + len(chunk)]
                chunk[:len(piece)] = piece
                sound.writeframes((np.clip(chunk, -1.0, 1.0) * 32767.0).round().astype("<i2").tobytes())
                release_pages(self._samples, start + len(chunk))
