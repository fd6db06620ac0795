"""Writing the talking face as an MP4 file (H.264 video, AAC audio).

The file is written under a temporary name beside the target and renamed
only when complete, so a crash, Ctrl-C or full disk never leaves a broken
file under the user's name.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from queue import Full, Queue

import av
import numpy as np
from tqdm import tqdm

from imagetalk.files import atomic_path, release_pages

__all__ = ["frame_count", "write_mp4"]

_AAC_FRAME = 1024  # samples per AAC frame
_QUEUE_FRAMES = 8  # frames waiting for the encoder: enough to overlap, few enough to stay small
_QUEUE_BYTES = 24 * 1024 * 1024  # ... and at most about this much of them


def frame_count(duration_s: float, fps: int) -> int:
    """How many video frames cover ``duration_s`` seconds (at least one)."""
    return max(1, math.ceil(duration_s * fps - 1e-9))


def write_mp4(path: str | os.PathLike[str], frames: Iterable[np.ndarray], n_frames: int, fps: int,
              audio: np.ndarray, sample_rate: int, progress: bool = False) -> Path:
    """Encode frames and audio into an MP4 file, atomically.

    Parameters
    ----------
    path : path-like
        The output file; its folder must exist.
    frames : iterable of (H, W, 3) uint8 arrays
        RGB frames with even width and height, exactly ``n_frames`` of them.
    n_frames : int
        Number of frames, used for the progress bar and to pad the audio so
        both streams last ``n_frames / fps`` seconds.
    fps : int
        Frames per second.
    audio : (N,) float32 array
        Mono samples in [-1, 1].
    sample_rate : int
        Audio samples per second.
    progress : bool
        Show a progress bar with ETA on standard error.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputError
        If the folder is missing or not writable.
    """
    with atomic_path(path) as temp:
        _encode(temp, frames, n_frames, fps, audio, sample_rate, progress)
    return Path(path)


def _encode(path: Path, frames: Iterable[np.ndarray], n_frames: int, fps: int, audio: np.ndarray,
            sample_rate: int, progress: bool) -> None:
    """Render (the caller's iterator) on this thread while a second thread encodes and muxes.

    A bounded queue keeps at most a few frames in memory, so a long job streams
    instead of piling up; libx264 releases the GIL, so the two overlap. The
    sound is encoded alongside the frames (see :class:`_Sound`), so neither
    its packets nor, for a track mapped from a file, its samples pile up.
    """
    total_samples = round(n_frames * sample_rate / fps)
    # No padded copy of the whole track: chunks are cut from it, and silence fills out the last ones.
    samples = np.asarray(audio, dtype=np.float32)
    queue: Queue[np.ndarray | None] = Queue(maxsize=_QUEUE_FRAMES)  # re-bounded by bytes at the first frame
    failure: list[BaseException] = []
    with av.open(str(path), mode="w", format="mp4") as container:
        sound = _Sound(container, samples, total_samples, sample_rate)
        encoder = threading.Thread(target=_encode_video, args=(container, queue, fps, n_frames, sound, failure),
                                   daemon=True)
        bar = tqdm(total=n_frames, unit="frame", desc="rendering", disable=not progress, leave=False)
        written = 0
        try:
            encoder.start()
            for rgb in frames:
                if written == 0:
                    # Big frames wait in fewer numbers: keep the queue near _QUEUE_BYTES whatever the size.
                    queue.maxsize = max(2, min(_QUEUE_FRAMES, _QUEUE_BYTES // max(rgb.nbytes, 1)))
                while not failure:
                    try:
                        queue.put(rgb, timeout=0.2)
                        break
                    except Full:
                        continue
                if failure:
                    break
                written += 1
                bar.update(1)
        finally:
            _finish(queue, encoder)
            bar.close()
        if failure:
            raise failure[0]
        if written != n_frames:
            raise RuntimeError(f"expected {n_frames} frames, got {written}")


class _Sound:
    """The AAC stream, encoded and muxed a little at a time, in step with the video.

    Exactly ``total`` samples are encoded: the track, cut or padded with
    silence to the video's length, in frames of 1024 samples from sample 0, so
    the packets are the same however the work is spread over time. Muxing them
    as the video goes keeps the file interleaved and no packet list in memory;
    reading the track in order and releasing what has been read keeps a track
    mapped from a file (:class:`~imagetalk.files.SampleSpool`) from becoming
    resident as a whole.
    """

    _RELEASE = 64 * _AAC_FRAME  # give back read pages about every 256 kB of samples

    def __init__(self, container, samples: np.ndarray, total: int, sample_rate: int) -> None:
        self._stream = container.add_stream("aac", rate=sample_rate, layout="mono")
        self._container = container
        self._samples = samples
        self._total = total
        self.sample_rate = sample_rate
        self._next = 0  # first sample not yet encoded
        self._released = 0

    def encode_until(self, stop: int) -> None:
        """Encode and mux every whole AAC frame of samples before ``stop`` (everything left at ``total``)."""
        stop = min(stop, self._total)
        while self._next < stop and (self._next + _AAC_FRAME <= stop or stop == self._total):
            start = self._next
            size = min(_AAC_FRAME, self._total - start)
            chunk = self._samples[start:start + size]
            if len(chunk) < size:
                chunk = np.concatenate([chunk, np.zeros(size - len(chunk), np.float32)])
            frame = av.AudioFrame.from_ndarray(np.ascontiguousarray(chunk)[None, :], format="flt", layout="mono")
            frame.sample_rate = self.sample_rate
            frame.pts = start
            frame.time_base = Fraction(1, self.sample_rate)
            self._container.mux(self._stream.encode(frame))
            self._next = start + size
            if self._next - self._released >= self._RELEASE:
                release_pages(self._samples, self._next)
                self._released = self._next

    def finish(self) -> None:
        """Encode what is left and flush the encoder."""
        self.encode_until(self._total)
        self._container.mux(self._stream.encode(None))
        release_pages(self._samples, len(self._samples))


def _finish(queue: Queue, encoder: threading.Thread) -> None:
    """Tell the encoder there are no more frames and wait for it, even after an error."""
    if not encoder.is_alive():
        return
    while True:
        try:
            queue.put(None, timeout=0.2)
            break
        except Full:
            if not encoder.is_alive():
                return
    encoder.join()


def _encode_video(container, queue: Queue, fps: int, n_frames: int, sound: _Sound,
                  failure: list[BaseException]) -> None:
    video = None
    try:
        index = 0
        while (rgb := queue.get()) is not None:
            if video is None:
                height, width = rgb.shape[:2]
                video = container.add_stream("libx264", rate=Fraction(fps, 1))
                video.width, video.height = width, height
                video.pix_fmt = "yuv420p"
                video.options = {"crf": "18", "preset": "veryfast"}
                video.codec_context.time_base = Fraction(1, fps)
            frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            frame.pts = index
            frame.time_base = Fraction(1, fps)
            container.mux(video.encode(frame))
            index += 1
            # The sound up to the end of this frame (muxed only once both streams exist: the header lists both).
            sound.encode_until(index * sound.sample_rate // fps)
        if video is not None:
            container.mux(video.encode(None))
        if index == n_frames:  # not after an interruption: the file is thrown away, so skip the rest of the sound
            sound.finish()
    except BaseException as error:  # handed to the rendering thread, which re-raises it
        failure.append(error)
        # Drain so the producer is never left blocked on a full queue.
        while queue.get() is not None:
            pass
