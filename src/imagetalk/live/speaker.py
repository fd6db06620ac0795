"""Speech for the live window, made in a background thread so the face keeps moving while the voice works.

Each text gets a request id. Its speech (in one go, or clause by clause when the pipeline offers
``speak_stream``) is padded with a lead silence, animated and converted to the output's samples;
each piece is put on :attr:`Speaker.ready` as a :class:`~imagetalk.live.schedule.Piece`, then the
request id to say that the text is done. A text that cannot be spoken puts its
:class:`~imagetalk.errors.ImageTalkError` there instead, for the window to show; a note for the window
(the words heard in a recording) is a ``str``.

A recording (:meth:`Speaker.submit_recording`) is one piece: its own samples, each syllable of its
transcript aligned in it, or of the words recognised (:func:`imagetalk.recorded.recorded_speech`).
"""

from __future__ import annotations

import os
import queue
import threading
from collections.abc import Callable, Iterable, Iterator

from imagetalk import pipeline
from imagetalk.errors import ImageTalkError
from imagetalk.live.clock import to_samples
from imagetalk.live.schedule import Piece
from imagetalk.types import Speech

__all__ = ["Speaker", "whole", "LEAD_S"]

#: The longest silence before an utterance's sound: as much as the mouth needs to take the first syllable's
#: shape before its sound (paper §4.1 rule 1; ``pipeline.lead_for``), no more.
LEAD_S = pipeline.PLAYBACK_LEAD_S
_WARM_TEXT = "啊"

Stream = Callable[[str, str, float], Iterable[Speech]]
#: What a request speaks, made in the speaker's thread: Speech pieces that play back to back.
Source = Callable[[], Iterable[Speech]]


def whole(text: str, voice: str, rate: float) -> Iterator[Speech]:
    """Speak in one go, or clause by clause if the pipeline offers it."""
    stream = getattr(pipeline, "speak_stream", None)
    if callable(stream):
        yield from stream(text, voice, rate)
    else:
        yield pipeline.speak(text, voice, rate)


class Speaker:
    """Text to ready pieces, in a background thread (or at once, if not threaded).

    Parameters
    ----------
    settings : Settings
        Voice, rate and timing; ``settings.voice`` speaks.
    seed : int
        Passed to ``pipeline.animate`` (only the pieces' mouths are used live: the window has its own life).
    stream : callable
        ``stream(text, voice, rate)`` yielding Speech pieces that play back to back.
    rate_hz, channels : int
        The output's sample rate and channel count.
    threaded : bool
        Make speech in a background thread; otherwise :meth:`submit` returns when it is ready.
    warm : bool
        Load the voice at once (in the thread if threaded), before the first text.

    Attributes
    ----------
    ready : queue.Queue
        Pieces, errors, and the ids of requests that are done, in order.
    busy : int
        Requests submitted and not done.
    warmed : threading.Event
        Set once the voice is loaded (at once without ``warm``).
    """

    def __init__(self, settings: pipeline.Settings, seed: int, stream: Stream, rate_hz: int, channels: int,
                 threaded: bool = True, warm: bool = True) -> None:
        self.settings, self.seed, self.stream = settings, seed, stream
        self.rate_hz, self.channels, self.threaded = rate_hz, channels, threaded
        self.ready: queue.Queue[Piece | ImageTalkError | str | int] = queue.Queue()
        self._requests: queue.Queue[tuple[int, Source, float] | None] = queue.Queue()
        self._count = 0
        self._lock = threading.Lock()
        self.busy = 0
        self.warmed = threading.Event()
        self._thread = None
        if threaded:
            self._thread = threading.Thread(target=self._loop, args=(warm,), name="imagetalk-speaker", daemon=True)
            self._thread.start()
        elif warm:
            self._warm()
        if not (threaded and warm):
            self.warmed.set()

    def submit(self, text: str, entered_s: float) -> int:
        """Speak ``text`` after the texts before it; return its request id.

        ``entered_s`` is ``time.perf_counter()`` when it was typed (for the latency figures).
        """
        voice, rate = self.settings.voice, self.settings.rate  # as it is now: a later /voice is for later texts
        return self._submit(lambda: self.stream(text, voice, rate), entered_s)

    def submit_recording(self, path: str | os.PathLike[str], text: str | None, entered_s: float) -> int:
        """Speak the recording at ``path`` after what is before it, ``text`` its transcript (None: recognised,
        and the words heard noted for the window); return its request id."""

        def source() -> Iterator[Speech]:
            from imagetalk import recorded  # the decoder and the aligner: only when a recording is spoken

            speech, _match = recorded.recorded_speech(path, text)
            if text is None or not text.strip():
                self.ready.put(f"heard: {recorded.transcript_of(speech)}")
            yield speech

        return self._submit(source, entered_s)

    def _submit(self, source: Source, entered_s: float) -> int:
        with self._lock:
            self._count += 1
            request = self._count
            self.busy += 1
        if self.threaded:
            self._requests.put((request, source, entered_s))
        else:
            self._make(request, source, entered_s)
        return request

    def close(self) -> None:
        if self._thread is not None:
            self._requests.put(None)

    def _warm(self) -> None:
        # Loading a voice (the neural models) takes a few tenths of a second: do it before the first Enter.
        try:
            pipeline.speak(_WARM_TEXT, self.settings.voice, self.settings.rate)
        except ImageTalkError as error:
            self.ready.put(error)
        finally:
            self.warmed.set()

    def _loop(self, warm: bool) -> None:
        if warm:
            self._warm()
        while (job := self._requests.get()) is not None:
            self._make(*job)

    def _make(self, request: int, source: Source, entered_s: float) -> None:
        try:
            for index, speech in enumerate(source()):
                lead = pipeline.lead_for(speech, self.settings, LEAD_S) if index == 0 else 0.0
                padded = pipeline.pad_speech(speech, lead, 0.0)
                timeline = pipeline.animate(padded, self.settings, self.seed)
                samples = to_samples(padded.audio, padded.sample_rate, self.rate_hz, self.channels)
                self.ready.put(Piece(request, index == 0, padded, timeline, samples, entered_s))
        except ImageTalkError as error:
            self.ready.put(error)
        finally:
            with self._lock:
                self.busy -= 1
            self.ready.put(request)
