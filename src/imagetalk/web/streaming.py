"""One utterance, sent to the page part by part as the voice makes it (see docs/web.md, "Streaming").

The voice speaks clause by clause (:func:`imagetalk.pipeline.speak_stream`). Each part is sent as soon as
it exists: its audio, and the vertex stream of the frames it adds. The parts are pieces of **one**
utterance on one clock: the first part starts with the lead silence (as long as the mouth needs to shape
the first syllable, :func:`imagetalk.pipeline.lead_for`), each part's audio starts at the sample where the
previous one ended, and a short silent tail closes the utterance, exactly as ``pad_speech(speech, lead_s)``
pads a whole sentence.

Every pose comes from :func:`imagetalk.pipeline.animate` of *all* the speech made so far (so blinks, the
head curve and the emotion of each sentence belong to the whole utterance, not to a part). A new part
can only change the last moments of the previous timeline (the last syllable no longer closes to rest;
the head's liveliness is smoothed across the new speech), so each message re-sends the frames from the
earliest time the timeline changed: the page overwrites them, well before it plays them. When the last
part is in, the frames sent equal those of the whole sentence animated in one go.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from imagetalk import pipeline
from imagetalk.errors import VoiceError
from imagetalk.types import Speech, Syllable, Timeline
from imagetalk.web.codec import encode_stream, wav_bytes

__all__ = ["StreamedUtterance"]

#: Once this much sound is waiting in the page, short parts are merged before they are sent: re-animating
#: the whole utterance per part would otherwise cost time growing with the square of its length.
_AHEAD_S = 4.0
#: A merged batch is sent once it holds this fraction of the sound already sent.
_BATCH_FRACTION = 0.1
#: The first part goes out with the frames of its first moments only (the lead silence and a little more);
#: the rest of its frames follow at once, in a ``frames`` message, long before they are shown.
_FIRST_FRAMES_S = 0.4


@dataclasses.dataclass
class _Sent:
    """How much of the utterance the page has: samples (lead included), frames, and their timeline."""

    samples: int = 0
    frames: int = 0
    timeline: Timeline | None = None
    first_at: float = 0.0  # perf_counter when the first part went out


class StreamedUtterance:
    """Messages for the page, one per part of an utterance, then the whole utterance for the MP4.

    Parameters
    ----------
    parts : iterator of Speech
        The voice's pieces, back to back (from ``pipeline.speak_stream``, or one from ``pipeline.speak``).
    view : pipeline.FaceView
        The face and expressions to pose.
    settings : pipeline.Settings
        Timing, life and emotions of the utterance.
    seed : int
        Seed of blinks, head motion and perturbation (one for the whole utterance).
    lead_s : float
        The longest silence before the first part: the lead is what the first syllable needs
        (:func:`imagetalk.pipeline.lead_for`), at most this.
    tail_s : float
        Silence after the last part.
    voice_lock : threading.Lock
        Held while the voice makes each part (the voices are not thread-safe).
    started : float
        ``time.perf_counter()`` when the request came in, for the timings reported.
    on_part : callable, optional
        Called after each part is made (the web app marks the session as in use).

    Attributes
    ----------
    speech, timeline : Speech, Timeline
        The whole utterance, once the last message has been made; ``None`` until then.
    lead_s : float
        The lead silence, once the first part has been made.
    """

    def __init__(self, parts: Iterator[Speech], view: pipeline.FaceView, settings: pipeline.Settings, seed: int,
                 lead_s: float, tail_s: float, voice_lock: threading.Lock, started: float,
                 on_part: Callable[[], None] | None = None) -> None:
        self._parts = parts
        self._view = view
        self._settings = settings
        self._seed = seed
        self._most_lead_s, self._tail_s = lead_s, tail_s
        self.lead_s = lead_s
        self._lock = voice_lock
        self._started = started
        self._on_part = on_part
        self._raw: list[Speech] = []  # every piece the voice made, in order
        self._items: tuple = ()
        self._spans: tuple[tuple[float, float], ...] = ()
        self._raw_samples = 0
        self._sent = _Sent()
        self._rest_of_first: tuple[Timeline, int] | None = None
        self._voice_ms = 0.0
        self._messages = 0
        self.speech: Speech | None = None
        self.timeline: Timeline | None = None

    # ------------------------------------------------------------------ the voice

    def _next_piece(self) -> Speech | None:
        began = time.perf_counter()
        with self._lock:
            piece = next(self._parts, None)
        self._voice_ms += (time.perf_counter() - began) * 1000
        if piece is not None:
            if self._raw and piece.sample_rate != self._raw[0].sample_rate:
                raise VoiceError("the voice changed its sample rate within an utterance; choose the other voice")
            # Spans shifted exactly as join_speech shifts them, so the whole is the same as one joined Speech.
            shift = self._raw_samples / piece.sample_rate
            self._items += piece.items
            self._spans += pipeline.shift_spans(piece.spans_s, shift)
            self._raw_samples += len(piece.audio)
            self._raw.append(piece)
        if self._on_part is not None:
            self._on_part()
        return piece

    # ------------------------------------------------------------------ the messages

    def first(self) -> dict[str, Any]:
        """The first part's message; raises the voice's error (an ``ImageTalkError``) if it cannot speak."""
        piece = self._next_piece()
        if piece is None:
            raise VoiceError("the voice made no sound for this text; type other text or choose the other voice")
        self.lead_s = pipeline.lead_for(piece, self._settings, self._most_lead_s)
        return self._message([piece], final=False, first_frames=math.ceil(_FIRST_FRAMES_S * self._settings.fps))

    def hand_over(self, started: float) -> None:
        """The first part, made in advance, goes out now for a request that came in at ``started``.

        The timings reported and the pace of the parts count from this request, not from the one that
        made the first part.
        """
        self._started = started
        self._sent.first_at = time.perf_counter()

    def rest(self) -> Iterator[dict[str, Any]]:
        """The following messages: the first part's remaining frames, then the parts, the last one with
        ``"last": true`` and the tail's silence."""
        if self._rest_of_first is not None:
            timeline, frames = self._rest_of_first
            self._rest_of_first = None
            start = self._sent.frames
            stream = self._encode(timeline, start, frames)
            self._sent.frames = frames
            yield {"type": "frames", "from_frame": start, "frames": frames, "fps": self._settings.fps,
                   "stream": stream}
        batch: list[Speech] = []
        last_took = 0.0
        while True:
            began = time.perf_counter()
            piece = self._next_piece()
            if piece is None:
                break
            last_took = time.perf_counter() - began
            batch.append(piece)
            if not self._may_wait(batch, last_took):
                yield self._message(batch, final=False)
                batch = []
        yield self._message(batch, final=True)

    def _may_wait(self, batch: list[Speech], next_takes_s: float) -> bool:
        """Whether to keep the batch for the next piece: only when the page has plenty to play meanwhile."""
        rate = batch[0].sample_rate
        sent_s = self._sent.samples / rate
        ahead_s = sent_s - (time.perf_counter() - self._sent.first_at)
        batch_s = sum(len(piece.audio) for piece in batch) / rate
        return ahead_s > _AHEAD_S + 2 * next_takes_s and batch_s < _BATCH_FRACTION * sent_s

    def _padded(self, final: bool) -> Speech:
        """All the speech so far, padded as ``pad_speech`` pads it; audio only when it is the whole."""
        rate = self._raw[0].sample_rate
        lead = round(self.lead_s * rate)
        tail = round(self._tail_s * rate) if final else 0
        spans = pipeline.shift_spans(self._spans, lead / rate)
        count = lead + self._raw_samples + tail
        if final:
            joined = Speech(np.concatenate([np.asarray(p.audio, np.float32) for p in self._raw]), rate,
                            self._items, self._spans, self._raw[0].voice)
            speech = pipeline.pad_speech(joined, self.lead_s, self._tail_s)
            assert len(speech.audio) == count and speech.spans_s == spans
            return speech
        # animate() reads the length of the audio, never its samples: a zero-stride stand-in costs nothing.
        return Speech(np.broadcast_to(np.float32(0.0), (count,)), rate, self._items, spans, self._raw[0].voice)

    def _encode(self, timeline: Timeline, start: int, end: int) -> bytes:
        fps = self._settings.fps
        neutral = self._view.face.mask.vertices_px
        offsets = [self._view.pose(timeline, index / fps) - neutral for index in range(start, end)]
        # The tongue, the gaze and the head's turn beside the pose, so the page paints them and orders the
        # surfaces in depth as the video does (ITWS version 4).
        tongue = [self._view.tongue(timeline, index / fps) for index in range(start, end)]
        gaze = [self._view.gaze(timeline, index / fps) for index in range(start, end)]
        head = [self._view.head_turn(timeline, index / fps) for index in range(start, end)]
        return encode_stream(offsets, fps, tongue=tongue, gaze=gaze, head=head) if offsets else b""

    def _message(self, batch: list[Speech], final: bool, first_frames: int | None = None) -> dict[str, Any]:
        first = self._sent.samples == 0
        rate = self._raw[0].sample_rate
        speech = self._padded(final)
        timeline = pipeline.animate(speech, self._settings, self._seed)
        fps = self._settings.fps
        frames = pipeline.Video(self._view.face, speech, timeline, fps).n_frames
        if self._sent.timeline is None:
            start_frame = 0
        else:
            changed = pipeline.first_change_s(self._sent.timeline, timeline)
            start_frame = max(0, min(math.floor(changed * fps) - 1, self._sent.frames))
        sent_frames = frames
        if first_frames is not None and first_frames < frames:
            sent_frames = first_frames
            self._rest_of_first = (timeline, frames)
        stream = self._encode(timeline, start_frame, sent_frames)
        pieces = [np.asarray(piece.audio, np.float32) for piece in batch]
        if first:
            pieces.insert(0, np.zeros(round(self.lead_s * rate), np.float32))
        if final:
            pieces.append(np.zeros(round(self._tail_s * rate), np.float32))
        audio = np.concatenate(pieces) if pieces else np.zeros(0, np.float32)
        start_sample = self._sent.samples
        now = time.perf_counter()
        if first:
            self._sent.first_at = now
        self._sent.samples, self._sent.frames, self._sent.timeline = start_sample + len(audio), sent_frames, timeline
        assert self._sent.samples == len(speech.audio)
        message: dict[str, Any] = {
            "type": "part", "index": self._messages, "last": final, "sample_rate": rate,
            "start_sample": start_sample, "samples": len(audio), "audio": wav_bytes(audio, rate),
            "from_frame": start_frame, "frames": sent_frames, "fps": fps, "stream": stream,
            "voice": speech.voice, "lead_s": self.lead_s, "server_ms": round((now - self._started) * 1000, 1),
            "voice_ms": round(self._voice_ms, 1)}
        if first:  # when the first syllable's sound begins, in the utterance (the page reports it)
            message["sound_s"] = next((span[0] for item, span in zip(speech.items, speech.spans_s, strict=True)
                                       if isinstance(item, Syllable)), self.lead_s)
        self._messages += 1
        if final:
            self.speech, self.timeline = speech, timeline
            message["duration"] = speech.duration_s
            message["syllables"] = [{"text": s.text, "spoken": s.spoken, "start": s.start_s, "end": s.end_s}
                                    for s in timeline.syllables]
        return message
