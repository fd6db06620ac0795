"""The live window's clock, and the sound output whose position it stands for.

The window draws ``pose(timeline, clock.time)``: the clock's time *is* the position on the player's
timeline, for the sound as for the face. Sound handed to the output at clock time ``t`` is heard from
``t + latency_s`` (the samples waiting in the device's buffer are not heard yet), so an utterance
started now has its keys placed at :meth:`Clock.heard_at`, and ``clock.time - start_s`` is then its
sound's playback position.

The clock is shaped like moderngl-window's timers (``time``, ``next_frame() -> (time, frame_time)``,
``start``/``pause``/``stop``) and reads a swappable source of seconds:

* :class:`Clock` on :func:`time.perf_counter`, the wall clock (the default). pygame has no
  sample-accurate playback position, but the mixer consumes samples at the nominal rate, so a
  monotonic clock measured from ``Channel.play`` tracks the sound to within the sound card's drift
  (parts per million);
* :class:`ManualClock`, moved by hand: tests and benchmarks step time exactly;
* :class:`DeviceClock`, the audio device's own count of the samples it has played, for an output
  that reports one (the latency is then already inside the position).

pygame is passed in, never imported here, so the clocks can be tested without it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

__all__ = ["Clock", "ManualClock", "DeviceClock", "Mixer", "Silent", "to_samples", "MIXER_RATE"]

#: What the mixer is asked for; the rate SDL gives is used.
MIXER_RATE = 48000
_MIXER_BUFFER = 512


class Clock:
    """Seconds on the player's timeline, read from a monotonic source.

    Parameters
    ----------
    source : callable, optional
        Seconds, monotonic (any origin); :func:`time.perf_counter` by default.
    latency_s : float
        Output latency: how long sound handed to the device now waits before it is heard.

    Examples
    --------
    >>> clock = ManualClock(latency_s=0.01)
    >>> clock.start()
    >>> clock.advance(0.5)
    >>> clock.next_frame()
    (0.5, 0.5)
    >>> clock.heard_at()
    0.51
    """

    def __init__(self, source: Callable[[], float] | None = None, latency_s: float = 0.0) -> None:
        self.source = source or time.perf_counter
        self.latency_s = latency_s
        self._origin: float | None = None
        self._paused_at: float | None = None
        self._last_frame = 0.0
        self.frames = 0

    @property
    def is_running(self) -> bool:
        """Started and not paused."""
        return self._origin is not None and self._paused_at is None

    @property
    def is_paused(self) -> bool:
        return self._paused_at is not None

    @property
    def time(self) -> float:
        """Seconds since :meth:`start`, not counting pauses (0 before the start)."""
        if self._origin is None:
            return 0.0
        return (self._paused_at if self._paused_at is not None else self.source()) - self._origin

    @time.setter
    def time(self, value: float) -> None:
        now = self.source()
        self._origin = now - value
        if self._paused_at is not None:
            self._paused_at = now

    def start(self) -> None:
        """Start at 0, or go on after :meth:`pause`."""
        if self._origin is None:
            self._origin = self.source()
        elif self._paused_at is not None:
            self._origin += self.source() - self._paused_at
            self._paused_at = None

    def pause(self) -> None:
        """Hold the time where it is until :meth:`start`."""
        if self.is_running:
            self._paused_at = self.source()

    def toggle_pause(self) -> None:
        if self.is_paused:
            self.start()
        else:
            self.pause()

    def stop(self) -> tuple[float, float]:
        """Stop; return the seconds covered and the frames per second drawn over them."""
        duration = self.time
        self._origin = self._paused_at = None
        return duration, (self.frames / duration if duration > 0 else 0.0)

    def next_frame(self) -> tuple[float, float]:
        """The time of the frame about to be drawn, and the time since the previous one (seconds).

        A frame made late is made for the time it is shown, never for "the next frame number", so
        a dropped frame does not delay the mouth behind the sound.
        """
        now = self.time
        frame_time, self._last_frame = now - self._last_frame, now
        self.frames += 1
        return now, frame_time

    def heard_at(self, time_s: float | None = None) -> float:
        """When sound handed to the output at ``time_s`` (now if ``None``) starts being heard."""
        return (self.time if time_s is None else time_s) + self.latency_s


class ManualClock(Clock):
    """A clock that moves only when told: :meth:`advance`, or setting :attr:`now` (seconds of its source)."""

    def __init__(self, now: float = 0.0, latency_s: float = 0.0) -> None:
        self.now = now
        super().__init__(lambda: self.now, latency_s)

    def advance(self, seconds: float) -> None:
        self.now += seconds


class DeviceClock(Clock):
    """The audio device's playback position as the clock.

    Parameters
    ----------
    position_s : callable
        Seconds of sound the device has played (frames played over its rate), for an output kept
        running (fed silence between utterances) so that the position moves while nothing is said.
        The samples counted have been heard, so there is no latency to add.

    Notes
    -----
    A device counts in buffers (512 samples, 10.7 ms at 48 kHz), so its position moves in steps; a
    pose sampled on a step is at most one buffer early, as with the wall clock's latency estimate.
    The position is kept monotonic: a device that is reset never sends the face back in time.
    """

    def __init__(self, position_s: Callable[[], float]) -> None:
        self._position = position_s
        self._latest = float("-inf")
        super().__init__(self._read, 0.0)

    def _read(self) -> float:
        self._latest = max(self._latest, float(self._position()))
        return self._latest


def to_samples(audio: np.ndarray, sample_rate: int, rate: int, channels: int) -> np.ndarray:
    """Float audio in [-1, 1] to interleaved int16 at the mixer's rate (linear resampling).

    Returns
    -------
    (N, channels) int16 array
        C-contiguous, ready for ``pygame.mixer.Sound(buffer=...)``.
    """
    audio = np.asarray(audio, np.float32)
    if sample_rate != rate and len(audio):
        n_out = max(1, round(len(audio) * rate / sample_rate))
        audio = np.interp(np.arange(n_out) * (sample_rate / rate), np.arange(len(audio)), audio)
    pcm = (np.clip(audio, -1.0, 1.0) * 32767).astype(np.int16)
    return np.ascontiguousarray(np.repeat(pcm[:, None], channels, axis=1))


class Mixer:
    """Sound out through pygame.mixer, on one channel; a piece may be queued behind the one playing.

    Parameters
    ----------
    pygame : module
        pygame, imported by the caller (this module does not need it to be installed).
    """

    def __init__(self, pygame) -> None:
        self._pygame = pygame
        pygame.mixer.init(frequency=MIXER_RATE, size=-16, channels=2, buffer=_MIXER_BUFFER)
        self.rate, _size, self.channels = pygame.mixer.get_init()
        # Samples waiting in SDL's buffer have not been heard yet.
        self.latency_s = _MIXER_BUFFER / self.rate
        self._channel = pygame.mixer.Channel(0)

    def play(self, samples: np.ndarray, queued: bool) -> None:
        """Play ``samples`` (from :func:`to_samples`) now, or after the sound playing if ``queued``."""
        sound = self._pygame.mixer.Sound(buffer=samples.tobytes())
        if queued:
            self._channel.queue(sound)
        else:
            self._channel.play(sound)

    def close(self) -> None:
        self._channel.stop()
        self._pygame.mixer.quit()


class Silent:
    """No sound device: the clock alone says where the (unheard) sound is."""

    rate = MIXER_RATE
    channels = 1
    latency_s = 0.0

    def play(self, samples: np.ndarray, queued: bool) -> None:
        pass

    def close(self) -> None:
        pass
