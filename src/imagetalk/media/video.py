"""Writing the talking face as a video: MP4, MOV, MKV, WebM, GIF or a folder of PNG frames and a WAV.

The format is chosen by the output's name (:mod:`imagetalk.media.formats`).
Every one is written under a temporary name beside the target and renamed only
when complete, so a crash, Ctrl-C or full disk never leaves a broken file under
the user's name; every one is encoded on a second thread while the frames are
rendered, with a few frames in memory at most.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from queue import Full, Queue
from typing import Protocol

import av
import av.filter
import cv2
import numpy as np
from tqdm import tqdm

from imagetalk.files import atomic_folder, atomic_path, release_pages
from imagetalk.media.formats import FOLDER, FORMATS, Format, Output, check_video_output

__all__ = ["frame_count", "write_mp4", "write_stream", "write_video"]

_AAC_FRAME = 1024  # samples per sound chunk handed to the encoder (an AAC frame; PyAV re-frames for others)
_QUEUE_FRAMES = 8  # frames waiting for the encoder: enough to overlap, few enough to stay small
_QUEUE_BYTES = 24 * 1024 * 1024  # ... and at most about this much of them


class Track(Protocol):
    """A sound track to encode: a float32 array, or one still growing (read only behind the frames)."""

    def __len__(self) -> int: ...

    def __getitem__(self, span: slice, /) -> np.ndarray: ...


def frame_count(duration_s: float, fps: int) -> int:
    """How many video frames cover ``duration_s`` seconds (at least one)."""
    return max(1, math.ceil(duration_s * fps - 1e-9))


def write_video(path: str | os.PathLike[str], frames: Iterable[np.ndarray], n_frames: int, fps: int,
                audio: np.ndarray, sample_rate: int, progress: bool = False) -> Path:
    """Encode frames and audio, atomically, in the format the name chooses.

    ``.mp4``, ``.mov``, ``.mkv``, ``.webm``, ``.gif`` (no sound), or a name
    ending in ``/`` for a folder of PNG frames and ``speech.wav``; no
    extension writes an MP4 with ``.mp4`` added (see
    :data:`imagetalk.media.formats.FORMATS`).

    Parameters
    ----------
    path : path-like
        The output; its folder must exist.
    frames : iterable of (H, W, 3) uint8 arrays
        RGB frames with even width and height, exactly ``n_frames`` of them.
    n_frames : int
        Number of frames, used for the progress bar and to pad the audio so
        both streams last ``n_frames / fps`` seconds.
    fps : int
        Frames per second (a GIF keeps at most 25 of them).
    audio : (N,) float32 array
        Mono samples in [-1, 1].
    sample_rate : int
        Audio samples per second.
    progress : bool
        Show a progress bar with ETA on standard error.

    Returns
    -------
    Path
        What was written (the folder, for frames).

    Raises
    ------
    SettingsError
        For a name no format has (before anything is rendered).
    OutputError
        If the folder is missing or not writable.
    """
    return _write(check_video_output(path), frames, n_frames, fps, audio, sample_rate, progress)


def write_mp4(path: str | os.PathLike[str], frames: Iterable[np.ndarray], n_frames: int, fps: int,
              audio: np.ndarray, sample_rate: int, progress: bool = False) -> Path:
    """:func:`write_video` as an MP4 (H.264 video, AAC audio) whatever the name."""
    return _write(Output(Path(path), FORMATS[".mp4"]), frames, n_frames, fps, audio, sample_rate, progress)


def write_stream(path: str | os.PathLike[str], frames: Iterable[np.ndarray], fps: int, track: Track,
                 sample_rate: int, progress: bool = False, expected_frames: int | None = None) -> Path:
    """:func:`write_video` while the sound is still being made: the frame count is known only at the end.

    Parameters
    ----------
    path : path-like
        As for :func:`write_video` (checked before the first frame is taken).
    frames : iterable of (H, W, 3) uint8 arrays
        The frames, however many there turn out to be.
    fps : int
        Frames per second.
    track : Track
        The sound: sliced (``track[a:b]``) as the frames go, so when a frame is
        yielded the samples up to its end must be in it; once the frames are
        exhausted, it holds the whole sound, cut or padded with silence to the
        frames' length as :func:`write_video` does.
    sample_rate : int
        Audio samples per second.
    progress : bool
        Show a progress bar on standard error.
    expected_frames : int, optional
        A guess of the frame count, for the progress bar only.

    Returns
    -------
    Path
        What was written.
    """
    return _write(check_video_output(path), frames, None, fps, track, sample_rate, progress, expected_frames)


def _write(output: Output, frames: Iterable[np.ndarray], n_frames: int | None, fps: int, audio: Track,
           sample_rate: int, progress: bool, expected_frames: int | None = None) -> Path:
    # No padded copy of the whole track: chunks are cut from it, and silence fills out the last ones.
    samples = np.asarray(audio, dtype=np.float32) if isinstance(audio, np.ndarray) else audio
    if output.format is FOLDER:
        from imagetalk.media.frames import FolderSink

        with atomic_folder(output.path) as temp:
            _encode(FolderSink(temp, samples, fps, sample_rate), frames, n_frames, progress, expected_frames)
    else:
        with atomic_path(output.path) as temp:
            sink = _ContainerSink(temp, output.format, fps, samples, sample_rate, n_frames)
            _encode(sink, frames, n_frames, progress, expected_frames)
    return output.path


def _encode(sink, frames: Iterable[np.ndarray], n_frames: int | None, progress: bool,
            expected_frames: int | None = None) -> None:
    """Take the frames (the caller's iterator) on this thread while a second thread encodes them (``sink.add``).

    This thread also readies each frame for the encoder and encodes its sound (``sink.prepare``). A bounded
    queue keeps at most a few frames in memory, so a long job streams
    instead of piling up; the encoders (libx264, libvpx, zlib) release the GIL,
    so the two overlap. The sound is encoded alongside the frames (see
    :class:`_Sound`), so neither its packets nor, for a track mapped from a
    file, its samples pile up. With ``n_frames`` ``None`` the frames are as
    many as the iterator gives (:func:`write_stream`).
    """
    queue: Queue[object | None] = Queue(maxsize=_QUEUE_FRAMES)  # re-bounded by bytes at the first frame
    failure: list[BaseException] = []
    exhausted = threading.Event()  # set once every frame is in the queue: the file may then be finished
    with sink:
        encoder = threading.Thread(target=_encode_video, args=(sink, queue, exhausted, failure), daemon=True)
        bar = tqdm(total=n_frames or expected_frames, unit="frame", desc="rendering", disable=not progress,
                   leave=False)
        written = 0
        try:
            encoder.start()
            for rgb in frames:
                if written == 0:
                    # Big frames wait in fewer numbers: keep the queue near _QUEUE_BYTES whatever the size.
                    queue.maxsize = max(2, min(_QUEUE_FRAMES, _QUEUE_BYTES // max(rgb.nbytes, 1)))
                # Converted (and the sound encoded) here, not on the encoder's thread: the encoder is the longest
                # chain of the work once the frames are drawn on several threads, and this thread mostly waits.
                prepared = sink.prepare(written, rgb)
                while not failure:
                    try:
                        queue.put(prepared, timeout=0.2)
                        break
                    except Full:
                        continue
                if failure:
                    break
                written += 1
                bar.update(1)
            else:
                if n_frames is None or written == n_frames:
                    sink.frames = written
                    exhausted.set()
        finally:
            _finish(queue, encoder)
            bar.close()
        if failure:
            raise failure[0]
        if n_frames is not None and written != n_frames:
            raise RuntimeError(f"expected {n_frames} frames, got {written}")


class _Sound:
    """The sound stream (AAC, Opus ...), encoded a little at a time, in step with the video, and muxed with it.

    Exactly ``total`` samples are encoded: the track, cut or padded with
    silence to the video's length (``total`` is set at :meth:`finish` when
    the track is still growing, so until then only samples already in it are
    read), in chunks of 1024 samples from sample 0, so
    the packets are the same however the work is spread over time. Muxing them
    as the video goes (the caller muxes what :meth:`encode_until` returns, after
    the frame it goes with) keeps the file interleaved and no packet list in memory;
    reading the track in order and releasing what has been read keeps a track
    mapped from a file (:class:`~imagetalk.files.SampleSpool`) from becoming
    resident as a whole.
    """

    _RELEASE = 64 * _AAC_FRAME  # give back read pages about every 256 kB of samples

    def __init__(self, container, codec: str, samples: Track, sample_rate: int, file_rate: int | None) -> None:
        # PyAV converts to the encoder's sample format, rate and frame size (one resampler per stream).
        self._stream = container.add_stream(codec, rate=file_rate or sample_rate, layout="mono")
        # Opened now, on this thread: it is encoded on the thread that hands over the frames, while the
        # encoder's thread writes the header (which would open any stream not yet open) and muxes.
        self._stream.codec_context.open()
        self._samples = samples
        self.total: int | None = None
        self.sample_rate = sample_rate
        self._next = 0  # first sample not yet encoded
        self._released = 0

    def encode_until(self, stop: int) -> list[av.Packet]:
        """Encode every whole chunk of samples before ``stop`` (everything left at ``total``): the packets.

        A track still growing may not yet hold the sound of a frame drawn right at the end of the speech made
        so far (the frame's end is rounded up): its last chunks are then encoded with a later frame, or at
        :meth:`finish`, when the track is whole. The packets are the same either way.
        """
        packets: list[av.Packet] = []
        total = self.total
        if total is not None:
            stop = min(stop, total)
        while self._next < stop and (self._next + _AAC_FRAME <= stop or stop == total):
            start = self._next
            size = _AAC_FRAME if total is None else min(_AAC_FRAME, total - start)
            chunk = self._samples[start:start + size]
            if len(chunk) < size:
                if total is None:
                    break  # not made yet (see above)
                chunk = np.concatenate([chunk, np.zeros(size - len(chunk), np.float32)])
            frame = av.AudioFrame.from_ndarray(np.ascontiguousarray(chunk)[None, :], format="flt", layout="mono")
            frame.sample_rate = self.sample_rate
            frame.pts = start
            frame.time_base = Fraction(1, self.sample_rate)
            packets += self._stream.encode(frame)
            self._next = start + size
            if self._next - self._released >= self._RELEASE:
                release_pages(self._samples, self._next)
                self._released = self._next
        return packets

    def finish(self, total: int) -> list[av.Packet]:
        """Encode what is left of ``total`` samples and flush the encoder: the packets."""
        self.total = total
        packets = self.encode_until(total) + list(self._stream.encode(None))
        release_pages(self._samples, len(self._samples))
        return packets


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


def _encode_video(sink, queue: Queue, exhausted: threading.Event, failure: list[BaseException]) -> None:
    try:
        index = 0
        while (prepared := queue.get()) is not None:
            sink.add(index, prepared)
            index += 1
        sink.finish(complete=exhausted.is_set())
    except BaseException as error:  # handed to the rendering thread, which re-raises it
        failure.append(error)
        # Drain so the producer is never left blocked on a full queue.
        while queue.get() is not None:
            pass


def _video_frame(rgb: np.ndarray, pix_fmt: str) -> av.VideoFrame:
    """``rgb`` as the frame handed to the encoder.

    For 4:2:0 (H.264, VP9) OpenCV converts it: the same BT.601 studio-range matrix as FFmpeg's swscale
    (values within 0.06 on average; chroma, averaged over each 2 x 2 block, differs by a few levels at sharp
    colour edges), in a quarter of swscale's time on our 512 px frames (0.33 against 0.8-1.5 ms), which the
    encoder's thread would otherwise spend for every frame. An odd width or height, which 4:2:0 cannot halve
    evenly, is left to swscale.

    The converted planes are handed over without a copy (``from_numpy_buffer``: the frame keeps the array,
    which nothing else holds). ``from_ndarray`` copied them holding the interpreter lock, 0.15-0.3 ms a frame
    during which the drawing threads' Python could not run. ``rgb`` itself is copied: the caller may reuse it.
    """
    height, width = rgb.shape[:2]
    if pix_fmt == "yuv420p" and height % 2 == 0 and width % 2 == 0:
        return av.VideoFrame.from_numpy_buffer(cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420), format="yuv420p")
    return av.VideoFrame.from_ndarray(rgb, format="rgb24")


class _ContainerSink:
    """One file through FFmpeg: the video stream made at the first frame (its size), the sound in step.

    A format with ``max_fps`` below the video's keeps evenly spaced frames; a
    GIF's frames go through :class:`_Palette` first. ``frames`` is set to the
    frame count before :meth:`finish`: the sound is cut or padded to it.
    """

    def __init__(self, path: Path, fmt: Format, fps: int, samples: Track, sample_rate: int,
                 n_frames: int | None = None) -> None:
        self._format = fmt
        self._fps = fps
        self._out_fps = min(fps, fmt.max_fps or fps)
        self.frames = 0
        self._container = av.open(str(path), mode="w", format=fmt.container)
        self._sound = None
        if fmt.audio_codec:
            self._sound = _Sound(self._container, fmt.audio_codec, samples, sample_rate, fmt.audio_rate)
            if n_frames is not None:  # known in advance: the sound is padded as it goes
                self._sound.total = round(n_frames * sample_rate / fps)
        self._video = None
        self._palette: _Palette | None = None
        self._written = 0  # frames in the file

    def __enter__(self) -> _ContainerSink:
        return self

    def __exit__(self, *_exc: object) -> None:
        self._container.close()

    def _open(self, first: av.VideoFrame) -> None:
        width, height = first.width, first.height
        video = self._container.add_stream(self._format.video_codec, rate=Fraction(self._out_fps, 1))
        video.width, video.height = width, height
        video.pix_fmt = self._format.pix_fmt
        video.options = dict(self._format.options)
        video.codec_context.time_base = Fraction(1, self._out_fps)
        self._video = video
        if self._format.pix_fmt == "pal8":
            self._palette = _Palette(first.to_ndarray(format="rgb24"), self._out_fps)

    def prepare(self, index: int, rgb: np.ndarray) -> tuple[av.VideoFrame, list[av.Packet]]:
        """Frame ``index`` (0-based, at the video's rate) as the encoder takes it (:func:`_video_frame`), and the
        sound up to its end encoded: on the caller's thread, for :meth:`add` on the encoder's."""
        sound = [] if self._sound is None else self._sound.encode_until((index + 1) * self._sound.sample_rate
                                                                        // self._fps)
        return _video_frame(rgb, self._format.pix_fmt), sound

    def add(self, index: int, prepared: tuple[av.VideoFrame, list[av.Packet]]) -> None:
        """Encode frame ``index`` (0-based, at the video's rate; from :meth:`prepare`), then mux its sound."""
        frame, sound = prepared
        if self._video is None:
            self._open(frame)
        # The frames kept at a lower rate: the one showing at each output frame's start (so of n frames,
        # ceil(n * out_fps / fps) are kept: frame_count of the same length at the lower rate).
        if index == self._written * self._fps // self._out_fps:
            frame.pts = self._written
            frame.time_base = Fraction(1, self._out_fps)
            for out in self._palette.apply(frame) if self._palette else (frame,):
                self._container.mux(self._video.encode(out))
            self._written += 1
        # The sound up to the end of this frame (muxed only once both streams exist: the header lists both).
        for packet in sound:
            self._container.mux(packet)

    def finish(self, complete: bool) -> None:
        """Flush the encoders; after an interruption skip the rest of the sound (the file is thrown away)."""
        if self._video is not None:
            for out in self._palette.flush() if self._palette else ():
                self._container.mux(self._video.encode(out))
            self._container.mux(self._video.encode(None))
        if complete and self._sound is not None:
            for packet in self._sound.finish(round(self.frames * self._sound.sample_rate / self._fps)):
                self._container.mux(packet)


class _Palette:
    """A GIF's 256 colours, made once from the first frame, and each frame mapped onto them.

    One palette for the whole clip keeps the still parts of the face identical
    from frame to frame (no shimmer, and the GIF encoder stores only the changed
    rectangle); the ordered (Bayer) dither is local, so a moving mouth does not
    stir the pixels around it as error diffusion would.
    """

    def __init__(self, first: np.ndarray, fps: int) -> None:
        height, width = first.shape[:2]
        time_base = Fraction(1, fps)
        make = av.filter.Graph()
        source = make.add_buffer(width=width, height=height, format="rgb24", time_base=time_base)
        generate = make.add("palettegen", "max_colors=256:stats_mode=full")
        out = make.add("buffersink")
        source.link_to(generate)
        generate.link_to(out)
        make.configure()
        frame = av.VideoFrame.from_ndarray(first, format="rgb24")
        frame.pts, frame.time_base = 0, time_base
        make.push(frame)
        make.push(None)
        palette = _pull(make)[0]
        self._graph = av.filter.Graph()
        self._source = self._graph.add_buffer(width=width, height=height, format="rgb24", time_base=time_base)
        colours = self._graph.add_buffer(width=palette.width, height=palette.height, format=palette.format.name,
                                         time_base=time_base)
        use = self._graph.add("paletteuse", "dither=bayer:bayer_scale=3:diff_mode=rectangle")
        sink = self._graph.add("buffersink")
        self._source.link_to(use, 0, 0)
        colours.link_to(use, 0, 1)
        use.link_to(sink)
        self._graph.configure()
        palette.pts, palette.time_base = 0, time_base
        colours.push(palette)
        colours.push(None)  # the filter keeps using the last palette it was given

    def apply(self, frame: av.VideoFrame) -> list[av.VideoFrame]:
        """The frame in the palette's colours (``pal8``)."""
        self._source.push(frame)
        return _pull(self._graph)

    def flush(self) -> list[av.VideoFrame]:
        """The frames the filter still holds."""
        self._source.push(None)
        return _pull(self._graph)


def _pull(graph) -> list[av.VideoFrame]:
    frames = []
    while True:
        try:
            frames.append(graph.pull())
        except (av.BlockingIOError, av.EOFError):
            return frames
