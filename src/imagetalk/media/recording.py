"""A user's own recording, read as it is: any sound file, or the sound of a video, decoded with PyAV.

The samples are kept as recorded: the same rate, the same length, nothing trimmed, normalised or resampled.
Only a recording of more than one channel is mixed down to one (the video's sound is mono), by the mean of its
channels. What cannot be used is refused in one line naming the problem and the fix (:class:`RecordingError`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from imagetalk.errors import RecordingError

__all__ = ["Recording", "read_recording", "MAX_RECORDING_S", "RATE_RANGE_HZ"]

#: The longest recording taken: half an hour (the alignment's memory grows with it).
MAX_RECORDING_S = 30 * 60.0
#: Sample rates the analysis can use, inclusive: telephone sound to studio masters.
RATE_RANGE_HZ = (8000, 192000)
#: The most channels mixed down (7.1 surround).
_MAX_CHANNELS = 8
#: A recording whose loudest 10 ms stays under this level (-50 dBFS) holds no speech.
_SILENT_RMS = 10 ** (-50 / 20)


@dataclass(frozen=True, eq=False)
class Recording:
    """A decoded recording.

    Attributes
    ----------
    samples : (N,) float32 array
        Mono samples in [-1, 1] at ``sample_rate``: the recording's own, its channels averaged if it had several.
    sample_rate : int
        The recording's own rate.
    channels : int
        How many channels it had.
    name : str
        How to call it in messages (the file's name).
    """

    samples: np.ndarray
    sample_rate: int
    channels: int
    name: str

    @property
    def duration_s(self) -> float:
        """Length in seconds."""
        return len(self.samples) / self.sample_rate


def read_recording(path: str | os.PathLike[str]) -> Recording:
    """Decode the sound of ``path``: WAV, MP3, M4A/AAC, FLAC, OGG/Opus, or a video file's first audio stream.

    Raises
    ------
    RecordingError
        If the file cannot be read, has no sound, is silent, is longer than :data:`MAX_RECORDING_S`, or has a
        sample rate outside :data:`RATE_RANGE_HZ` or more than eight channels.
    """
    import av

    name = os.path.basename(os.fspath(path))
    if not os.path.isfile(path):
        raise RecordingError(f"recording {name!r} does not exist; give the path of a sound or video file")
    try:
        with av.open(os.fspath(path)) as container:
            streams = container.streams.audio
            if not streams:
                raise RecordingError(f"{name!r} has no sound; give a recording (WAV, MP3, M4A, FLAC, OGG) or a "
                                     "video with sound")
            stream = streams[0]
            rate, channels = _check_format(stream, name)
            duration = float(stream.duration * stream.time_base) if stream.duration and stream.time_base else None
            if duration is not None and duration > MAX_RECORDING_S + 1.0:
                raise _too_long(name, duration)
            samples = _decode(container, stream, rate, channels, name)
    except RecordingError:
        raise
    except (av.error.FFmpegError, UnicodeDecodeError, ValueError, OSError) as error:
        raise RecordingError(f"cannot read {name!r} as a recording ({_reason(error)}); give a WAV, MP3, M4A, FLAC "
                             "or OGG file, or a video with sound") from None
    if len(samples) / rate > MAX_RECORDING_S:
        raise _too_long(name, len(samples) / rate)
    if not len(samples) or _loudest_rms(samples, rate) < _SILENT_RMS:
        raise RecordingError(f"recording {name!r} is silent; give a recording of someone speaking")
    return Recording(samples, rate, channels, name)


def _check_format(stream, name: str) -> tuple[int, int]:
    rate = int(stream.codec_context.sample_rate or stream.sample_rate or 0)
    channels = int(stream.codec_context.channels or 0) if hasattr(stream.codec_context, "channels") else 0
    channels = channels or len(stream.codec_context.layout.channels)
    low, high = RATE_RANGE_HZ
    if not low <= rate <= high:
        raise RecordingError(f"recording {name!r} has a sample rate of {rate} Hz, outside {low}-{high} Hz; "
                             "convert it, e.g. ffmpeg -i IN -ar 44100 OUT.wav")
    if not 1 <= channels <= _MAX_CHANNELS:
        raise RecordingError(f"recording {name!r} has {channels} channels, more than {_MAX_CHANNELS}; mix it down, "
                             "e.g. ffmpeg -i IN -ac 1 OUT.wav")
    return rate, channels


def _decode(container, stream, rate: int, channels: int, name: str) -> np.ndarray:
    """All of the stream's samples as one float32 mono array, at the stream's own rate."""
    import av

    # Float planar at the stream's own rate and layout: a format change only, no resampling.
    resampler = av.AudioResampler(format="fltp", layout=stream.codec_context.layout, rate=rate)
    pieces: list[np.ndarray] = []
    total = 0
    limit = int((MAX_RECORDING_S + 1.0) * rate)
    for frame in container.decode(stream):
        for converted in resampler.resample(frame):
            pieces.append(_mono(converted.to_ndarray()))
            total += len(pieces[-1])
        if total > limit:
            raise _too_long(name, total / rate)
    pieces.extend(_mono(converted.to_ndarray()) for converted in resampler.resample(None))
    samples = np.concatenate(pieces) if pieces else np.zeros(0, np.float32)
    return np.clip(samples, -1.0, 1.0).astype(np.float32, copy=False)


def _mono(planes: np.ndarray) -> np.ndarray:
    """One float32 channel of ``(channels, samples)`` planes: the only one, or the mean of several."""
    if planes.shape[0] == 1:
        return planes[0].astype(np.float32, copy=False)
    return planes.mean(axis=0, dtype=np.float64).astype(np.float32)


def _loudest_rms(samples: np.ndarray, rate: int) -> float:
    """The RMS of the loudest 10 ms of the recording."""
    step = max(1, rate // 100)
    usable = len(samples) // step * step
    if not usable:
        return float(np.sqrt(np.mean(np.square(samples, dtype=np.float64))))
    blocks = samples[:usable].reshape(-1, step).astype(np.float64)
    return float(np.sqrt(np.mean(blocks ** 2, axis=1)).max())


def _too_long(name: str, duration_s: float) -> RecordingError:
    return RecordingError(f"recording {name!r} lasts {duration_s / 60:.1f} minutes, more than the "
                          f"{MAX_RECORDING_S / 60:.0f} allowed; cut it into parts, e.g. ffmpeg -i IN -ss 0 -t 1800 "
                          "OUT.wav")


def _reason(error: BaseException) -> str:
    text = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
    return text[:120]
