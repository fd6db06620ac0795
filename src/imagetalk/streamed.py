"""A text to a video file in one pass: the voice speaks the next clause while the frames of the last are drawn.

``say(face, text).save(path)`` makes the whole sound first, then draws and encodes every frame. On two
cores that leaves one idle for most of the voice's time and the voice's core idle for all of the
drawing. :func:`save_said` runs the voice on a thread of its own (LiteRT releases the interpreter while
it computes) beside the drawing, which itself runs beside the encoder (:func:`~imagetalk.media.video.write_stream`).

The frames are the same as ``say``'s, bit for bit. Each pose comes from :func:`~imagetalk.pipeline.animate`
of all the speech made so far, and a frame is drawn only once it lies :data:`SETTLED_S` before the end of
that speech. More speech changes only the last moments of a timeline: the closing of the last syllable,
and the head's liveliness across the join. Measured on a 64 s text, 37 clauses changed nothing more than
0.6 s back. So that this is a guarantee and not a hope, every new timeline is compared with the one the
frames so far came from (:func:`~imagetalk.pipeline.first_change_s`, which errs early). Should a clause ever
reach back into drawn frames, the file is dropped and the whole video drawn again from the finished speech.

Voices that count a whole text's spans in one buffer (espeak and a recorded pool) are not made clause by
clause, and they are fast: for them this is ``say(...).save(path)``. So it is for texts of more than
:data:`STREAMED_MOST_SYLLABLES` syllables (about seven minutes of speech), whose memory would otherwise grow
with their length.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
from collections.abc import Iterator
from queue import Queue

import numpy as np

from imagetalk import pipeline
from imagetalk.errors import VoiceError
from imagetalk.files import SampleSpool, return_freed_memory
from imagetalk.footprint import release_speech_models
from imagetalk.framing import framed
from imagetalk.settings import TAIL_S, VIDEO_LEAD_S, Settings
from imagetalk.speech import speak_clauses
from imagetalk.text.syllables import to_items
from imagetalk.types import ExpressionPool, Face, Speech, Syllable, Timeline

__all__ = ["SETTLED_S", "STREAMED_MOST_SYLLABLES", "save_said"]

#: Frames this far before the end of the speech made so far are drawn. A new clause was measured to
#: change at most the last 0.6 s; the margin costs nothing but a little overlap at the end.
SETTLED_S = 2.0
#: Longer texts are spoken first and drawn after. Drawing beside the voice keeps the voice's models and the
#: timeline of the whole speech at once, and their sum grows with the length: measured at 512 px, 460 MB for
#: 60 s of speech, 473 MB for 222 s and 497 MB for 600 s (about 3,000 syllables), against a flat 350 MB when the
#: voice has finished and let go of its models before the first frame (docs/performance.md).
STREAMED_MOST_SYLLABLES = 2000
#: A new timeline is made once this much more speech is in, or this share of what is in, whichever is more:
#: animating is linear in the speech's length, so a fixed step would cost the square of it for long texts.
_STEP_S, _STEP_SHARE = 1.0, 0.08

_log = logging.getLogger(__name__)


class _Unsettled(Exception):
    """A new clause changed a frame that was already drawn."""


_DONE = object()  # the voice has spoken every clause
#: A one-shot process gives glibc's freed pages back every this many pieces: the voice's varying buffers and
#: the drawing's frames, freed on three threads, otherwise let the resident memory creep up with the length.
_TRIM_EVERY = 8


def _start_voice(voice, items, rate: float, spool: SampleSpool, pieces: Queue, stop: threading.Event,
                 release: bool = False) -> threading.Thread:
    """Speak ``items`` clause by clause on a thread: each piece's samples go to ``spool``, the piece to ``pieces``.

    With ``release``, the voice's and the text's models are dropped once the last clause is made
    (:func:`~imagetalk.footprint.release_speech_models`), so they do not stay through the last frames.
    """
    def run() -> None:
        made = 0
        try:
            for piece in speak_clauses(voice, items, rate):
                if piece.sample_rate != voice.sample_rate:  # a voice must speak at the rate it announces
                    raise VoiceError(f"voice {voice.name!r} announced {voice.sample_rate} Hz but spoke at "
                                     f"{piece.sample_rate} Hz; choose another voice")
                if stop.is_set():
                    return
                spool.append(piece.audio)
                pieces.put(piece)
                made += 1
                if release and made % _TRIM_EVERY == 0:  # see _TRIM_EVERY
                    return_freed_memory(collect=False)  # the frames and buffers are freed as they go: no cycles
            # The tail's silence is in the track before the last frames are drawn, so they sound it as they go,
            # and two seconds more: the encoder reads whole chunks, and the last frame (fps >= 1) may end after it.
            # The writer cuts the sound to the frames at the end; the video's speech stops at the tail.
            spool.append(np.zeros(round(TAIL_S * voice.sample_rate) + 2 * voice.sample_rate, np.float32))
            if release:  # every clause is made: nothing uses the voice now
                release_speech_models()
            pieces.put(_DONE)
        except BaseException as error:  # handed to the drawing thread, which raises it
            pieces.put(error)

    thread = threading.Thread(target=run, name="imagetalk-voice", daemon=True)
    thread.start()
    return thread


@dataclasses.dataclass
class _Heard:
    """The speech made so far, joined and padded as :func:`~imagetalk.pipeline.speak_padded` does it."""

    sample_rate: int
    lead: int  # samples of lead silence
    voice: str = ""
    items: tuple = ()
    spans: tuple[tuple[float, float], ...] = ()
    samples: int = 0  # of speech, the lead not counted
    done: bool = False  # every clause is in, and the tail after them

    def add(self, piece: Speech) -> None:
        # Shifted in seconds as join_into shifts them, so that the spans equal those of the whole text.
        self.items += piece.items
        self.spans += pipeline.shift_spans(piece.spans_s, self.samples / self.sample_rate)
        self.samples += len(piece.audio)
        self.voice = self.voice or piece.voice

    @property
    def length(self) -> int:
        """Samples of the padded speech so far: lead, speech, and the tail once it is done."""
        return self.lead + self.samples + (round(TAIL_S * self.sample_rate) if self.done else 0)

    def speech(self, audio: np.ndarray | None = None) -> Speech:
        """The padded speech so far. Without ``audio``, a stand-in of the right length: animate reads no more."""
        samples = np.broadcast_to(np.float32(0.0), (self.length,)) if audio is None else audio
        return Speech(samples, self.sample_rate, self.items,
                      pipeline.shift_spans(self.spans, self.lead / self.sample_rate), self.voice)


class _Drawing:
    """The frames, drawn as the speech comes in (:meth:`frames` is what the video writer takes)."""

    def __init__(self, face: Face, settings: Settings, seed: int, pool: ExpressionPool | None, heard: _Heard,
                 pieces: Queue, settled_s: float) -> None:
        self._face, self._settings, self._seed, self._pool = face, settings, seed, pool
        self._heard, self._pieces, self._settled_s = heard, pieces, settled_s
        self.view: pipeline.FaceView | None = None
        self.timeline: Timeline | None = None  # the one the frames so far were drawn from
        self.drawn = 0

    def take(self, wait: bool) -> None:
        """Join the pieces that are in, first waiting for one if ``wait``; raise the voice's error."""
        while not self._heard.done and (wait or not self._pieces.empty()):
            wait = False
            piece = self._pieces.get()
            if piece is _DONE:
                self._heard.done = True
            elif isinstance(piece, BaseException):
                raise piece
            else:
                self._heard.add(piece)

    def animate(self) -> Timeline:
        """The timeline of the speech so far, checked against the one the drawn frames came from."""
        timeline = framed(self._face, pipeline.animate(self._heard.speech(), self._settings, self._seed),
                          self._settings.frame)
        if self.view is None:  # as Video.view makes it (the crop depends on the face, not on the speech)
            self.view = pipeline.FaceView.of(self._face, self._settings.size, self._pool, timeline.crop_px)
        fps = self._settings.fps
        if self.drawn and pipeline.first_change_s(self.timeline, timeline) <= (self.drawn - 1) / fps:
            raise _Unsettled
        self.timeline = timeline
        return timeline

    def frames(self) -> Iterator[np.ndarray]:
        """Every frame in order; once they are all out, :attr:`timeline` is that of the whole speech."""
        from imagetalk.media.video import frame_count

        fps, heard = self._settings.fps, self._heard
        animated_s = 0.0
        while not heard.done:
            self.take(wait=True)  # one piece at least, and every other that is in
            speech_s = heard.length / heard.sample_rate
            if heard.done or speech_s - animated_s < max(_STEP_S, _STEP_SHARE * animated_s):
                continue
            animated_s = speech_s
            timeline = self.animate()
            settled = frame_count(max(0.0, speech_s - self._settled_s), fps)
            yield from self._draw(timeline, settled)
        timeline = self.animate()
        yield from self._draw(timeline, frame_count(heard.length / heard.sample_rate, fps))

    def _draw(self, timeline: Timeline, stop: int) -> Iterator[np.ndarray]:
        """The frames from :attr:`drawn` up to ``stop`` of ``timeline``, counted as each goes out."""
        fps = self._settings.fps
        for frame in self.view.frames(timeline, [index / fps for index in range(self.drawn, stop)]):
            self.drawn += 1
            yield frame


def save_said(face: Face, text: str, path: str | os.PathLike[str], settings: Settings = Settings(), seed: int = 0,
              pool: ExpressionPool | None = None, progress: bool = False, settled_s: float = SETTLED_S,
              release: bool = False) -> pipeline.Video:
    """``say(face, text, settings, seed, pool).save(path)``, with the voice, the drawing and the encoding at once.

    Parameters
    ----------
    face : Face
        The fitted face.
    text : str
        Chinese text, Traditional or Simplified.
    path : path-like
        The video to write (atomically), in the format its name says.
    settings, seed, pool
        As for :func:`~imagetalk.pipeline.say`.
    progress : bool
        Show a progress bar on standard error.
    settled_s : float
        How far behind the end of the speech made so far frames are drawn (:data:`SETTLED_S`).
    release : bool
        Drop the voice's and the text's models once the speech is made (about 150 MB): for a process that
        will not speak again (``imagetalk say``); a later use loads them again.

    Returns
    -------
    Video
        The video ``say`` makes, already written to ``path``.

    Raises
    ------
    ImageTalkError
        As ``say`` and ``Video.save`` raise them; nothing is left under ``path``.
    """
    from imagetalk.media.formats import check_video_output
    from imagetalk.media.video import write_stream

    items = to_items(text)  # the text and the output are checked before anything starts
    check_video_output(path)
    voice = pipeline.voice_of(settings.voice)
    syllables = sum(isinstance(item, Syllable) for item in items)
    if callable(getattr(voice, "speak_into", None)) or not callable(getattr(voice, "speak_clauses", None)) \
            or syllables > STREAMED_MOST_SYLLABLES:
        video = pipeline.say(face, text, settings, seed, pool)
        if release:  # the voice's models go before the drawing: what keeps a long job's memory flat
            release_speech_models()
        video.save(path, progress=progress)
        return video
    rate = voice.sample_rate
    heard = _Heard(rate, round(VIDEO_LEAD_S * rate))
    pieces: Queue = Queue()
    stop = threading.Event()
    redraw = False
    with SampleSpool() as spool:
        spool.append(np.zeros(heard.lead, np.float32))
        thread = _start_voice(voice, items, settings.rate, spool, pieces, stop, release)
        drawing = _Drawing(face, settings, seed, pool, heard, pieces, settled_s)
        try:
            write_stream(path, drawing.frames(), settings.fps, spool, rate, progress,
                         expected_frames=_expected_frames(len(items), settings))
        except _Unsettled:
            _log.info("a clause changed frames already drawn; drawing the video again from the whole speech")
            redraw = True
            while not heard.done:
                drawing.take(wait=True)
        finally:
            stop.set()
            thread.join()
        speech = heard.speech(spool.samples()[:heard.length])
    if redraw:
        video = pipeline.video_of(face, speech, pipeline.animate(speech, settings, seed), settings, pool)
        video.save(path, progress=progress)
        return video
    video = pipeline.Video(face, speech, drawing.timeline, settings.fps, settings.size, pool)
    video.__dict__["view"] = drawing.view  # Video.view is a cached property: keep the view already made
    return video


def _expected_frames(n_items: int, settings: Settings) -> int:
    # About four syllables a second at rate 1: for the progress bar only, until the voice has finished.
    return round((n_items / 4.0 / settings.rate + VIDEO_LEAD_S + TAIL_S) * settings.fps)
